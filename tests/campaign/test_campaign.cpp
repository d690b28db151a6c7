#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <thread>

#include "cli.hpp"
#include "granevo/campaign/campaign.hpp"
#include "granevo/campaign/ledger.hpp"
#include "granevo/error.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
using namespace granevo::campaign;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

json tetra_config(long budget = 900, int replicates = 1) {
  return {{"name", "tetra test"},
          {"objective", "sum-dist"},
          {"n_spheres", 4},
          {"seed", 3},
          {"optimizer", {{"variant", "full"}, {"sigma0", 0.5}}},
          {"budget", {{"max_evaluations", budget}}},
          {"fitness", {{"replicates", replicates}, {"common_random_numbers", false}}},
          {"outputs", {{"plots", false}}}};
}

fs::path fresh(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("granevo_campaign_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  return dir;
}

std::map<std::string, json> by_id(const fs::path& dir) {
  std::map<std::string, json> out;
  for (const auto& r : read_ledger(dir / "evaluations.jsonl")) {
    REQUIRE(out.count(r["id"]) == 0);  // exactly once
    out[r["id"]] = r;
  }
  return out;
}

CampaignSummary run_serial(Campaign c, const CampaignCallbacks& callbacks = {}) {
  SerialEvaluator serial;
  const auto fitness = make_fitness(c.config(), c.directory());
  return c.run(serial, *fitness, callbacks);
}

}  // namespace

TEST_CASE("a geometric campaign finds the tetrahedron and writes its outputs", "[unit][campaign]") {
  const fs::path dir = fresh("tetra");
  auto config = tetra_config(3000);
  config["budget"]["target"] = 2.4494897430;
  const auto s = run_serial(Campaign::create(CampaignConfig::from_json(config), dir));
  CHECK(s.termination == "target reached");
  CHECK(s.best_quantity == Approx(std::sqrt(6.0)).epsilon(1e-10));
  CHECK(s.evaluations < 3000);
  for (const char* f : {"evaluations.jsonl", "checkpoint.json", "best.json", "best.stl", "best.vtk", "report.md",
                        "config.json", "summary.json", "campaign.log"})
    CHECK(fs::exists(dir / f));
  const json best = io::read_json(dir / "best.json");
  CHECK(best["quantity"].get<double>() == Approx(std::sqrt(6.0)).epsilon(1e-10));
  CHECK(best["angles"].size() == 6);
  CHECK(best["centers"].size() == 4);
  CHECK(best["descriptors"]["contacts"].get<int>() >= 5);
  CHECK(io::read_text(dir / "report.md").find("target reached") != std::string::npos);
  // Running a finished campaign again evaluates nothing.
  const auto again = run_serial(Campaign::open(dir));
  CHECK(again.evaluated_now == 0);
  CHECK(again.best_quantity == s.best_quantity);
  fs::remove_all(dir);
}

TEST_CASE("a campaign stopped between generations resumes to the uninterrupted result", "[unit][campaign]") {
  const auto config = CampaignConfig::from_json(tetra_config(600, 2));
  const fs::path a = fresh("whole"), b = fresh("stopped");
  const auto whole = run_serial(Campaign::create(config, a));
  CampaignCallbacks stop_early;
  stop_early.after_generation = [](long g) { return g < 17; };
  const auto first = run_serial(Campaign::create(config, b), stop_early);
  CHECK(first.termination == "stopped by the caller");
  CHECK(first.evaluations < whole.evaluations);
  const auto resumed = run_serial(Campaign::open(b));
  CHECK(resumed.evaluated_now + first.evaluated_now == whole.evaluations);
  CHECK(resumed.best_quantity == whole.best_quantity);
  CHECK(resumed.best_angles == whole.best_angles);
  const auto la = by_id(a), lb = by_id(b);
  CHECK(la.size() == lb.size());
  for (const auto& [id, r] : la) {
    REQUIRE(lb.count(id));
    CHECK(lb.at(id)["kind"] == r["kind"]);
    if (r["kind"] == "replicate") CHECK(lb.at(id)["x"] == r["x"]);
  }
  fs::remove_all(a);
  fs::remove_all(b);
}

TEST_CASE("kill -9 at any moment, then resume: no evaluation lost or repeated, same result", "[unit][campaign]") {
  const fs::path whole = fresh("kill_whole");
  const fs::path config_file = whole.string() + ".json";
  io::write_json(config_file, tetra_config(1500, 2));
  REQUIRE(testing::run_cli({"evolve", config_file.string(), "--out", whole.string(), "--quiet"}).exit_code == 0);
  const auto reference = by_id(whole);
  const json reference_best = io::read_json(whole / "best.json");

  for (std::size_t kill_after : {150u, 900u, 2400u}) {  // ledger lines written before the kill
    const fs::path dir = fresh("kill_" + std::to_string(kill_after));
    const pid_t pid = ::fork();
    REQUIRE(pid >= 0);
    if (pid == 0) {
      ::execl(GRANEVO_CLI_PATH, GRANEVO_CLI_PATH, "evolve", config_file.c_str(), "--out", dir.c_str(), "--quiet",
              static_cast<char*>(nullptr));
      ::_exit(127);
    }
    // Wait until the ledger holds kill_after lines, then kill without warning.
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (std::chrono::steady_clock::now() < deadline) {
      std::ifstream ledger(dir / "evaluations.jsonl");
      const auto lines = std::count(std::istreambuf_iterator<char>(ledger), std::istreambuf_iterator<char>(), '\n');
      if (static_cast<std::size_t>(lines) >= kill_after) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    ::kill(pid, SIGKILL);
    int status = 0;
    ::waitpid(pid, &status, 0);
    INFO("killed after " << kill_after << " ledger lines");
    CHECK(WIFSIGNALED(status));
    const auto before = read_ledger(dir / "evaluations.jsonl");
    CHECK(before.size() >= kill_after);
    CHECK(before.size() < reference.size());

    const auto r = testing::run_cli({"resume", dir.string(), "--quiet"});
    REQUIRE(r.exit_code == 0);
    const auto resumed = by_id(dir);
    CHECK(resumed.size() == reference.size());
    for (const auto& [id, rec] : reference) {
      REQUIRE(resumed.count(id));
      if (rec["kind"] == "evaluation") CHECK(resumed.at(id)["quantity"] == rec["quantity"]);
    }
    // Everything finished before the kill was kept, not re-evaluated.
    for (const auto& rec : before) {
      const json& again = resumed.at(rec["id"]);
      const char* key = rec["kind"] == "replicate" ? "value" : "quantity";
      CHECK(again.at(key) == rec.at(key));
      CHECK(again.at("wall_seconds") == rec.at("wall_seconds"));  // the same record, not a re-run
    }
    const json best = io::read_json(dir / "best.json");
    CHECK(best["quantity"] == reference_best["quantity"]);
    CHECK(best["angles"] == reference_best["angles"]);
    fs::remove_all(dir);
  }
  fs::remove_all(whole);
  fs::remove(config_file);
}

TEST_CASE("a failed candidate is recorded with its error, scored last, and the campaign goes on", "[unit][campaign]") {
  const fs::path dir = fresh("failing");
  const auto config = CampaignConfig::from_json(tetra_config(120));
  auto c = Campaign::create(config, dir);
  // A user's fitness that fails in a region of the search space.
  CallableFitness fitness([](const std::vector<double>& x, std::uint64_t) {
    if (x[0] > 1.5) throw std::runtime_error("engine crashed on this shape");
    double s = 0;
    for (double v : x) s += v * v;
    return s;
  });
  SerialEvaluator serial;
  const auto s = c.run(serial, fitness);
  CHECK(s.evaluations >= 120);
  CHECK(s.failed > 0);
  CHECK(s.failed < s.evaluations);
  int failed_records = 0;
  for (const auto& r : read_ledger(dir / "evaluations.jsonl"))
    if (r["kind"] == "evaluation" && r["status"] == "failed") {
      ++failed_records;
      CHECK(r["message"].get<std::string>().find("engine crashed") != std::string::npos);
      CHECK(r["fitness"].is_null());
    }
  CHECK(failed_records == s.failed);
  CHECK(io::read_text(dir / "report.md").find("engine crashed") != std::string::npos);
  fs::remove_all(dir);
}

TEST_CASE("campaign configuration errors name the key path and the value", "[unit][campaign]") {
  auto bad = [](json j) {
    try {
      (void)CampaignConfig::from_json(j);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  json c = tetra_config();
  c["n_spheres"] = 1;
  CHECK(bad(c) == "n_spheres: must be an integer in [2, 60], got 1");
  c = tetra_config();
  c["objective"] = "stiffness";
  CHECK(bad(c).find("objective: must be one of stiffest, softest") == 0);
  c = tetra_config();
  c["budget"]["max_evaluation"] = 5;
  CHECK(bad(c) == "budget.max_evaluation: unknown key");
  c = tetra_config();
  c["colour"] = "red";
  CHECK(bad(c) == "colour: unknown key");
  c = tetra_config();
  c["fitness"]["replicates"] = 0;
  CHECK(bad(c) == "fitness.replicates: must be an integer in [1, 1000], got 0");
  c = tetra_config();
  c["initial_angles"] = {0, 0};
  CHECK(bad(c).find("initial_angles: must hold 2 (n_spheres - 1) = 6 angles") == 0);
  c = tetra_config();
  c.erase("budget");
  CHECK(bad(c).find("budget: needs max_evaluations") == 0);
  c = tetra_config();
  c["triaxial"] = {{"particles", {{"count", 100}}}};
  CHECK(bad(c).find("triaxial: applies only to the DEM objectives") == 0);
  // The optimiser's own options are checked when the campaign starts, with the same paths.
  c = tetra_config();
  c["optimizer"]["sigma0"] = -1;
  const fs::path dir = fresh("badopt");
  CHECK_THROWS_WITH(Campaign::create(CampaignConfig::from_json(c), dir), Catch::Contains("optimizer.sigma0"));
  // The command line says the same, one line, non-zero exit.
  const fs::path file = dir.string() + ".json";
  c = tetra_config();
  c["budget"]["max_evaluations"] = -3;
  io::write_json(file, c);
  const auto r = testing::run_cli({"evolve", file.string(), "--out", dir.string()});
  CHECK(r.exit_code == 2);
  CHECK(r.err == "granevo: error: budget.max_evaluations: must be >= 0, got -3\n");
  // A DEM campaign's triaxial section is checked against the protocol before the folder exists.
  fs::remove_all(dir);
  json dem = {{"objective", "softest"}, {"n_spheres", 3}, {"budget", {{"max_evaluations", 4}}}};
  for (const auto& [section, expected] :
       std::vector<std::pair<json, std::string>>{{{{"particles", {{"count", -5}}}}, "triaxial.particles.count"},
                                                 {{{"preset", "quick"}}, "triaxial.preset: must be \"fitness\" or \"full\""},
                                                 {{{"timeout_s", "long"}}, "triaxial.timeout_s: must be a number"},
                                                 {{{"loading", {{"final_strian", 0.01}}}}, "triaxial.loading.final_strian"}}) {
    dem["triaxial"] = section;
    io::write_json(file, dem);
    const auto d = testing::run_cli({"evolve", file.string(), "--out", dir.string()});
    INFO(section.dump() << " -> " << d.err);
    CHECK(d.exit_code == 2);
    CHECK(d.err.find(expected) != std::string::npos);
    CHECK_FALSE(fs::exists(dir));
  }
  fs::remove(file);
  fs::remove_all(dir);
}

TEST_CASE("a folder holding a campaign is not overwritten", "[unit][campaign]") {
  const fs::path dir = fresh("twice");
  const auto config = CampaignConfig::from_json(tetra_config(30));
  (void)run_serial(Campaign::create(config, dir));
  CHECK_THROWS_WITH(Campaign::create(config, dir), Catch::Contains("already holds a campaign"));
  CHECK_THROWS_WITH(Campaign::open(dir / "nothing"), Catch::Contains("holds no campaign"));
  fs::remove_all(dir);
}
