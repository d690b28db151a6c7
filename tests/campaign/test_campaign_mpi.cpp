#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <map>
#include <set>

#include "cli.hpp"
#include "granevo/campaign/ledger.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {
const std::string kMpirun = "mpirun --allow-run-as-root --oversubscribe -np 3 ";
}

TEST_CASE("under mpirun the campaign gives the serial result, every task once", "[mpi][campaign]") {
  const fs::path base = fs::temp_directory_path() / ("granevo_mpi_" + std::to_string(::getpid()));
  fs::remove_all(base);
  fs::create_directories(base);
  const json config = {{"objective", "sum-dist"},
                       {"n_spheres", 4},
                       {"seed", 5},
                       {"optimizer", {{"variant", "active"}}},
                       {"budget", {{"max_evaluations", 400}}},
                       {"fitness", {{"replicates", 2}, {"common_random_numbers", false}}},
                       {"outputs", {{"plots", false}}}};
  io::write_json(base / "c.json", config);
  const auto mpi = testing::run_cli({"evolve", (base / "c.json").string(), "--out", (base / "mpi").string(), "--quiet"},
                                    kMpirun);
  INFO(mpi.err);
  REQUIRE(mpi.exit_code == 0);
  CHECK(mpi.err.find("3 ranks (1 scheduler, 2 evaluating)") != std::string::npos);
  REQUIRE(testing::run_cli({"evolve", (base / "c.json").string(), "--out", (base / "serial").string(), "--quiet"})
              .exit_code == 0);
  const auto a = campaign::read_ledger(base / "mpi" / "evaluations.jsonl");
  const auto b = campaign::read_ledger(base / "serial" / "evaluations.jsonl");
  CHECK(a.size() == b.size());
  std::map<std::string, json> serial;
  for (const auto& r : b) serial[r["id"]] = r;
  std::set<std::string> seen;
  for (const auto& r : a) {
    CHECK(seen.insert(r["id"]).second);
    REQUIRE(serial.count(r["id"]));
    if (r["kind"] == "replicate") CHECK(r["value"] == serial[r["id"]]["value"]);
  }
  CHECK(io::read_json(base / "mpi" / "best.json")["angles"] == io::read_json(base / "serial" / "best.json")["angles"]);
  // A configuration error under mpirun is one clear message and a non-zero exit on every rank.
  const auto bad = testing::run_cli({"evolve", (base / "missing.json").string(), "--out", (base / "x").string()}, kMpirun);
  INFO("the bad-input run printed: " << bad.err);
  CHECK(bad.exit_code != 0);
  CHECK(bad.err.find("cannot read") != std::string::npos);
  fs::remove_all(base);
}

TEST_CASE("a tiny DEM campaign runs under mpirun -np 2 and matches the serial one", "[mpi][dem][campaign]") {
  const fs::path base = fs::temp_directory_path() / ("granevo_mpi_dem_" + std::to_string(::getpid()));
  fs::remove_all(base);
  fs::create_directories(base);
  // Two compact trimers of 100 clumps each: a few seconds per packing.
  const json config = {{"objective", "softest"},
                       {"n_spheres", 3},
                       {"seed", 4},
                       {"initial_angles", {0.0, 0.0, 1.3, 0.0}},
                       {"optimizer", {{"variant", "rank-mu"}, {"lambda", 2}, {"sigma0", 0.05}}},
                       {"budget", {{"max_evaluations", 2}}},
                       {"triaxial", {{"particles", {{"count", 100}}}}},
                       {"outputs", {{"plots", false}}}};
  io::write_json(base / "c.json", config);
  const auto mpi = testing::run_cli({"evolve", (base / "c.json").string(), "--out", (base / "mpi").string(), "--quiet"},
                                    "mpirun --allow-run-as-root --oversubscribe -np 2 ");
  INFO(mpi.err);
  REQUIRE(mpi.exit_code == 0);
  CHECK(mpi.err.find("2 ranks (1 scheduler, 1 evaluating)") != std::string::npos);
  REQUIRE(testing::run_cli({"evolve", (base / "c.json").string(), "--out", (base / "serial").string(), "--quiet"})
              .exit_code == 0);
  std::map<std::string, json> serial;
  for (const auto& r : campaign::read_ledger(base / "serial" / "evaluations.jsonl")) serial[r["id"]] = r;
  int evaluations = 0;
  for (const auto& r : campaign::read_ledger(base / "mpi" / "evaluations.jsonl")) {
    if (r["kind"] != "evaluation") continue;
    ++evaluations;
    INFO(r.dump());
    REQUIRE(r["status"] == "ok");
    const double E = r["quantity"].get<double>();
    CHECK(E > 1e6);   // a physical band for 5 mm polymer trimers at 85 kPa: 1-200 MPa
    CHECK(E < 2e8);
    CHECK(E == serial.at(r["id"])["quantity"].get<double>());  // same seeds, same engine: same number
  }
  CHECK(evaluations == 2);
  fs::remove_all(base);
}
