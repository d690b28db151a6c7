// Bad inputs to compare / diagnose / calibrate / synthesize: one clear error naming the problem,
// exit code 2, before any simulation runs (unit: no LIGGGHTS run).
#include <catch2/catch.hpp>

#include "scratch.hpp"
#include <filesystem>

#include "cli.hpp"
#include "granevo/calibration/dataset.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
namespace fs = std::filesystem;

namespace {

const std::string kGood = std::string(GRANEVO_SOURCE_DIR) + "/tests/data/datasets/good";
const std::string kBroken = std::string(GRANEVO_SOURCE_DIR) + "/tests/data/datasets/broken";

fs::path scratch(const std::string& name) { return testing::scratch_dir("granevo_cal_cli_", name); }

testing::CliResult run(std::vector<std::string> args) { return testing::run_cli(args); }

}  // namespace

TEST_CASE("compare refuses bad inputs with one clear error", "[unit][calibration]") {
  const fs::path dir = scratch("compare");
  auto r = run({"compare", "/no/such/dataset", "--out", (dir / "o").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::StartsWith("granevo: error: DATASET: must be a dataset folder, got '/no/such/dataset'"));

  r = run({"compare", kBroken, "--out", (dir / "o").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("problems") && Catch::Contains("a.csv:3:2: axial_stress_Pa: not a number"));

  r = run({"compare", kGood, "--out", (dir / "o").string(), "--seeds", "1"});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("--seeds: must be >= 2"));

  io::write_json(dir / "m1.json", {{"effects", {{{"name", "magic"}}}}});
  r = run({"compare", kGood, "--model", (dir / "m1.json").string(), "--out", (dir / "o").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("effects[0].name: must be one of:") && Catch::Contains("rolling_resistance") &&
                        Catch::Contains("\"magic\""));

  io::write_json(dir / "m2.json", {{"effects", {{{"name", "friction"}, {"parameters", {{"coefficient", 7}}}}}}});
  r = run({"compare", kGood, "--model", (dir / "m2.json").string(), "--out", (dir / "o").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("effects[0].parameters.coefficient: must lie in [0.05, 1]") && Catch::Contains("got 7"));

  io::write_json(dir / "m3.json", {{"protocol", {{"contact", {{"frictoin", 0.3}}}}}});
  r = run({"compare", kGood, "--model", (dir / "m3.json").string(), "--out", (dir / "o").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("frictoin"));

  io::write_text(dir / "m4.json", "{\"effects\": [}");
  r = run({"compare", kGood, "--model", (dir / "m4.json").string(), "--out", (dir / "o").string()});
  CHECK(r.exit_code != 0);
  CHECK_THAT(r.err, Catch::Contains("m4.json"));

  r = run({"compare", kGood, "--effects", "/no/such/folder", "--out", (dir / "o").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("--effects: must be a folder of effect descriptions, got '/no/such/folder'"));

  // An experiment the engine cannot run (3 particles make a sample under 2 particles wide).
  calibration::Dataset d = calibration::load_dataset(kGood);
  d.experiments[1].n_particles = 3;
  write_dataset(dir / "tiny", d);
  r = run({"compare", (dir / "tiny").string(), "--out", (dir / "o").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("experiment tri_p085k") && Catch::Contains("particles.count"));
  fs::remove_all(dir);
}

TEST_CASE("diagnose, calibrate and synthesize refuse bad inputs with one clear error", "[unit][calibration]") {
  const fs::path dir = scratch("others");
  auto r = run({"diagnose", kGood, "--candidates", "friction,levitation", "--out", (dir / "o").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("--candidates: must name effects of the library") && Catch::Contains("'levitation'"));

  r = run({"diagnose", kGood, "--budget", "0", "--out", (dir / "o").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("--budget: must be >= 1"));

  r = run({"diagnose", kGood, "--minimiser", "simplex", "--out", (dir / "o").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("--minimiser: must be auto, cmaes or line, got 'simplex'"));

  r = run({"diagnose", kGood, "--criterion", "aic", "--out", (dir / "o").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("--criterion"));

  r = run({"calibrate", kGood, "--add", "levitation", "--out", (dir / "o").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("--add: must name an effect of the library") && Catch::Contains("'levitation'"));

  r = run({"calibrate", kGood, "--out", (dir / "o").string()});
  CHECK(r.exit_code != 0);
  CHECK_THAT(r.err, Catch::Contains("--add"));

  // A user effects folder with a broken effect: every problem listed.
  fs::create_directories(dir / "fx");
  io::write_text(dir / "fx" / "bad.json", R"({"name": "bad", "description": "x", "fragment": "bad.liggghts", "parameters": []})");
  io::write_text(dir / "fx" / "bad.liggghts", "#@set contact.friction = {{mu}}\n");
  r = run({"calibrate", kGood, "--add", "bad", "--effects", (dir / "fx").string(), "--out", (dir / "o").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("bad.liggghts:1") && Catch::Contains("must be listed in the description's \"touches\"") &&
                        Catch::Contains("'mu' is not a parameter of bad"));

  io::write_json(dir / "spec.json", {{"experiments", {{{"id", "a"}, {"shape", "blob"}, {"confining_pressure_Pa", 1e5}, {"n_particles", 50}}}}});
  r = run({"synthesize", (dir / "spec.json").string(), "--out", (dir / "d").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("blob"));
  io::write_json(dir / "spec2.json", {{"experiments", {{{"id", "a"}, {"shape", "tri"}, {"confining_pressure_Pa", 1e5}, {"n_particles", 50},
                                                        {"colour", "red"}}}}});
  r = run({"synthesize", (dir / "spec2.json").string(), "--out", (dir / "d").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("experiments[0]") && Catch::Contains("colour"));
  fs::remove_all(dir);
}
