// The calibration commands on the run service with the engine: `mpirun -np 3 granevo diagnose`
// gives the serial diagnosis, and `kill -9` during a diagnosis + `granevo resume DIR` gives the
// uninterrupted one with every finished run kept ([mpi][dem]: two experiments of 64 triangle
// trimers to 2 % strain, 2 fitting + 2 held-out seeds, 2 candidates with a budget of 2: 32
// runs of ~1.3 core-s per diagnosis; ~2 core-minutes for the three diagnoses).
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <filesystem>
#include <set>
#include <thread>

#include "cli.hpp"
#include "granevo/calibration/dataset.hpp"
#include "granevo/io/files.hpp"
#include "granevo/runs/ledger.hpp"

using namespace granevo;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// The physics of a result file: every core-time figure (machine- and load-dependent) removed.
json physics(json j) {
  if (j.is_object()) {
    json out = json::object();
    for (auto& [k, v] : j.items())
      if (k.find("core_seconds") == std::string::npos && k.find("core_hours") == std::string::npos) out[k] = physics(v);
    return out;
  }
  if (j.is_array())
    for (auto& v : j) v = physics(v);
  return j;
}

std::vector<std::string> diagnose_args(const fs::path& data, const fs::path& out) {
  return {"diagnose", data.string(), "--out", out.string(), "--seeds", "2", "--validation-seeds", "2", "--budget", "2",
          "--candidates", "friction,damping", "--measured-sample-factor", "0.25", "--no-plot", "--quiet"};
}

std::map<std::string, json> runs_by_id(const fs::path& ledger) {
  std::map<std::string, json> out;
  for (const auto& r : runs::read_ledger(ledger)) {
    INFO(r["id"]);
    CHECK(out.emplace(r["id"].get<std::string>(), r).second);  // each run once
  }
  return out;
}

}  // namespace

TEST_CASE("mpirun -np 3 diagnose equals serial, and kill -9 + resume equals uninterrupted (engine)", "[mpi][dem][calibration]") {
  const fs::path base = fs::temp_directory_path() / ("granevo_runs_cli_" + std::to_string(::getpid()));
  fs::remove_all(base);
  fs::create_directories(base);
  calibration::Dataset d = calibration::load_dataset(std::string(GRANEVO_SOURCE_DIR) + "/examples/datasets/trimer_hidden_friction");
  d.experiments.resize(2);  // 40 and 100 kPa
  const fs::path data = base / "data";
  calibration::write_dataset(data, d);

  // 1. The serial reference (2 threads).
  const auto serial = testing::run_cli(diagnose_args(data, base / "serial"));
  INFO(serial.err);
  REQUIRE(serial.exit_code == 0);
  const json reference = io::read_json(base / "serial" / "diagnosis.json");
  const auto reference_runs = runs_by_id(base / "serial" / "runs.jsonl");
  CHECK(reference["engine"]["runs"] == reference_runs.size());
  CHECK(io::read_json(base / "serial" / "command.json")["command"] == "diagnose");

  // 2. Under mpirun: rank 0 schedules, ranks 1-2 run. The same diagnosis, the same runs.
  const auto mpi = testing::run_cli(diagnose_args(data, base / "mpi"), "mpirun --allow-run-as-root --oversubscribe -np 3 ");
  INFO(mpi.err);
  REQUIRE(mpi.exit_code == 0);
  CHECK(physics(io::read_json(base / "mpi" / "diagnosis.json")) == physics(reference));
  const auto mpi_runs = runs_by_id(base / "mpi" / "runs.jsonl");
  REQUIRE(mpi_runs.size() == reference_runs.size());
  std::set<int> workers;
  for (const auto& [id, r] : mpi_runs) {
    REQUIRE(reference_runs.count(id));
    CHECK(r["value"]["curve"] == reference_runs.at(id)["value"]["curve"]);  // bit-identical curves
    workers.insert(r["worker"].get<int>());
  }
  CHECK(workers == std::set<int>{1, 2});

  // 3. kill -9 in the middle of a diagnosis, then `granevo resume DIR`.
  const fs::path killed = base / "killed";
  const pid_t child = ::fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    std::vector<std::string> args = diagnose_args(data, killed);
    args.insert(args.begin(), GRANEVO_CLI_PATH);
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    ::execv(GRANEVO_CLI_PATH, argv.data());
    ::_exit(127);
  }
  const std::size_t kill_at = reference_runs.size() / 2;
  std::size_t seen = 0;
  for (int i = 0; i < 6000 && seen < kill_at; ++i) {  // at most 10 min
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    seen = runs::read_ledger(killed / "runs.jsonl").size();
  }
  REQUIRE(::kill(child, SIGKILL) == 0);
  int status = 0;
  REQUIRE(::waitpid(child, &status, 0) == child);
  REQUIRE(WIFSIGNALED(status));
  const std::size_t before = runs::read_ledger(killed / "runs.jsonl").size();
  CHECK(before >= kill_at);
  CHECK(before < reference_runs.size());
  CHECK_FALSE(fs::exists(killed / "diagnosis.json"));

  const auto resumed = testing::run_cli({"resume", killed.string()});
  INFO(resumed.err);
  REQUIRE(resumed.exit_code == 0);
  CHECK(physics(io::read_json(killed / "diagnosis.json")) == physics(reference));
  const auto all = runs_by_id(killed / "runs.jsonl");  // each run once
  CHECK(all.size() == reference_runs.size());
  int second_session = 0;
  for (const auto& [id, r] : all) {
    REQUIRE(reference_runs.count(id));
    CHECK(r["value"]["curve"] == reference_runs.at(id)["value"]["curve"]);
    second_session += r["session"] == 2;
  }
  CHECK(second_session == static_cast<int>(reference_runs.size() - before));  // nothing finished was run again
  fs::remove_all(base);
}
