// Campaign objectives, the two-objective mode, snapping, racing and the final stage, on the
// geometric objectives and the noisy surrogate test function (no LIGGGHTS: milliseconds per
// evaluation).
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <thread>

#include "cli.hpp"
#include "granevo/campaign/campaign.hpp"
#include "granevo/campaign/ledger.hpp"
#include "granevo/error.hpp"
#include "granevo/geometry/cluster.hpp"
#include "granevo/io/cluster_io.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
using namespace granevo::campaign;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

fs::path fresh(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("granevo_selection_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  return dir;
}

/// A noisy campaign on the surrogate (4.9 % noise): racing from 1 to 4 packings, a final stage
/// of 4 shapes x 8 fresh packings.
json surrogate_config(long simulations = 240) {
  return {{"name", "surrogate test"},
          {"objective", "surrogate-stiffest"},
          {"n_spheres", 4},
          {"seed", 2},
          {"optimizer", {{"variant", "rank-mu"}, {"sigma0", 0.5}}},
          {"budget", {{"max_simulations", simulations}}},
          {"fitness", {{"replicates", 1}, {"racing", {{"enabled", true}, {"max_replicates", 4}}}}},
          {"final_stage", {{"candidates", 4}, {"replicates", 8}}},
          {"outputs", {{"plots", false}, {"shapes", false}}}};
}

std::string error_of(const json& config) {
  try {
    (void)CampaignConfig::from_json(config);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

CampaignSummary run_serial(Campaign c, const CampaignCallbacks& callbacks = {}) {
  SerialEvaluator serial;
  const auto fitness = make_fitness(c.config(), c.directory());
  return c.run(serial, *fitness, callbacks);
}

std::map<std::string, json> by_id(const fs::path& dir) {
  std::map<std::string, json> out;
  for (const auto& r : read_ledger(dir / "evaluations.jsonl")) {
    REQUIRE(out.count(r["id"]) == 0);
    out[r["id"]] = r;
  }
  return out;
}

}  // namespace

TEST_CASE("objectives: unknown names and incomplete two-objective modes are refused with the list", "[unit][campaign]") {
  json c = surrogate_config();
  c["objective"] = "stiffer";
  std::string e = error_of(c);
  CHECK(e.find("objective: must be one of stiffest, softest, strongest, weakest, densest, loosest, most-dilatant, "
               "least-dilatant, surrogate-stiffest, sum-dist, second-moment, max-sum-dist, ring, got \"stiffer\"") !=
        std::string::npos);
  c.erase("objective");
  c["objectives"] = {"stiffest"};
  e = error_of(c);
  CHECK(e.find("objectives: two-objective mode needs exactly two objective names (valid objectives: stiffest, softest") !=
        std::string::npos);
  c["objectives"] = {"stiffest", "porous"};
  CHECK(error_of(c).find("objectives[1]: must be one of stiffest") != std::string::npos);
  c["objectives"] = {"stiffest", "softest"};
  CHECK(error_of(c).find("needs two different quantities") != std::string::npos);
  c["objectives"] = {"stiffest", "loosest"};
  c["objective"] = "stiffest";
  CHECK(error_of(c).find("give either \"objective\" (one) or \"objectives\"") != std::string::npos);
  c.erase("objectives");
  c["pareto"] = {{"weight", 0.3}};
  CHECK(error_of(c).find("pareto: applies only to the two-objective mode") != std::string::npos);
  c = surrogate_config();
  c.erase("objective");
  CHECK(error_of(c).find("objective: is required: one of stiffest") != std::string::npos);
}

TEST_CASE("every example campaign configuration is valid", "[unit][campaign]") {
  int n = 0;
  for (const auto& entry : fs::directory_iterator(fs::path(GRANEVO_SOURCE_DIR) / "examples")) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("evolve_", 0) != 0 || entry.path().extension() != ".json") continue;
    INFO(name);
    CHECK_NOTHROW(CampaignConfig::from_json(io::read_json(entry.path())));
    ++n;
  }
  CHECK(n >= 9);
}

TEST_CASE("objectives: peak strength and dilatancy need the full protocol", "[unit][campaign]") {
  json c = {{"objective", "strongest"}, {"n_spheres", 3}, {"budget", {{"max_evaluations", 10}}}};
  // Without a preset the full 4 % test is chosen (and recorded in the configuration) ...
  const CampaignConfig ok = CampaignConfig::from_json(c);
  CHECK(ok.triaxial["preset"] == "full");
  CHECK(ok.objective().needs_full_protocol);
  CHECK(ok.objective().quantity == "peak_deviator_Pa");
  CHECK(CampaignConfig::from_json(ok.to_json()).triaxial["preset"] == "full");
  // ... an explicit fitness preset, or a test that stops before 2 %, is refused.
  c["triaxial"] = {{"preset", "fitness"}};
  CHECK(error_of(c).find("triaxial.preset: must be \"full\" for objective \"strongest\"") != std::string::npos);
  c["objective"] = "most-dilatant";
  c["triaxial"] = {{"loading", {{"final_strain", 0.01}}}};
  CHECK(error_of(c).find("triaxial.loading.final_strain: must be >= 0.02 for objective \"most-dilatant\"") !=
        std::string::npos);
  // The packing fraction comes from every protocol; the two-objective mode checks both objectives.
  c = {{"objectives", {"stiffest", "loosest"}}, {"n_spheres", 3}, {"budget", {{"max_evaluations", 10}}},
       {"triaxial", {{"preset", "fitness"}}}};
  const CampaignConfig two = CampaignConfig::from_json(c);
  CHECK(two.second_objective()->quantity == "packing_fraction");
  CHECK_FALSE(two.second_objective()->maximise);
  c["objectives"] = {"loosest", "weakest"};
  CHECK(error_of(c).find("triaxial.preset: must be \"full\" for objective \"weakest\"") != std::string::npos);
}

TEST_CASE("racing and the final stage on the noisy surrogate: a re-measured winner with its probability",
          "[unit][campaign]") {
  const fs::path dir = fresh("racing");
  const auto s = run_serial(Campaign::create(CampaignConfig::from_json(surrogate_config()), dir));
  CHECK(s.termination == "simulations budget");
  const auto ledger = read_ledger(dir / "evaluations.jsonl");
  long simulations = 0, raced = 0, candidates = 0, final_runs = 0;
  for (const auto& r : ledger) {
    if (r["kind"] == "evaluation") {
      ++candidates;
      simulations += static_cast<long>(r["replicates"].size());
      if (r["replicates"].size() > 1) ++raced;
      CHECK(r["replicates"].size() <= 4);
      CHECK(r["fitness_replicates"].size() == r["replicates"].size());
    }
    if (r["kind"] == "replicate" && r.value("stage", "") == "final") ++final_runs;
  }
  CHECK(simulations >= 240);
  CHECK(simulations < 240 + 9 * 4);  // stops at the first generation end past the budget
  CHECK(raced > 0);                  // some selections were uncertain ...
  CHECK(raced < candidates);         // ... not all
  CHECK(final_runs == 4 * 8);
  const json f = io::read_json(dir / "final.json");
  REQUIRE(f["finalists"].size() == 4);
  CHECK(f["finalists"][0]["label"] == "distribution centre");
  for (const auto& e : f["finalists"]) CHECK(e["quantity_values"].size() == 8);
  const double p = f["probability_winner_better"].get<double>();
  CHECK(p >= 0.5);
  CHECK(p <= 1.0);
  // The winner is the finalist with the highest re-measured mean (the surrogate is maximised).
  double best = 0;
  for (const auto& e : f["finalists"]) best = std::max(best, e["quantity"].get<double>());
  CHECK(f["winner"]["quantity"].get<double>() == best);
  // Its noise-free value lies on the compact plateau: within 3 % of the surrogate's 57 MPa top.
  const int w = f["winner"]["index"].get<int>();
  double truth = 0;
  for (const auto& r : ledger)
    if (r["id"] == "final-c0" + std::to_string(w) + "-r0") truth = r["details"]["noise_free_Pa"].get<double>();
  CHECK(truth > 0.97 * 57e6);
  const json best_json = io::read_json(dir / "best.json");
  CHECK(best_json["final_stage"]["label"] == f["winner"]["label"]);
  const std::string report = io::read_text(dir / "report.md");
  CHECK(report.find("## Final stage") != std::string::npos);
  CHECK(report.find("**Winner: ") != std::string::npos);
  fs::remove_all(dir);
}

TEST_CASE("racing campaigns killed mid-search or cut inside the final stage resume to the uninterrupted ledger and winner", "[unit][campaign]") {
  const fs::path whole = fresh("race_whole");
  const fs::path config_file = whole.string() + ".json";
  io::write_json(config_file, surrogate_config(150));
  REQUIRE(testing::run_cli({"evolve", config_file.string(), "--out", whole.string(), "--quiet"}).exit_code == 0);
  const auto reference = by_id(whole);
  const json reference_final = io::read_json(whole / "final.json");
  const std::size_t lines = read_ledger(whole / "evaluations.jsonl").size();
  REQUIRE(lines > 100);
  {
    // Killed inside the final stage (its 32 replicate lines come last; on the surrogate they
    // take microseconds, too fast to kill reliably, so the ledger is cut there instead).
    const fs::path dir = fresh("race_torn");
    fs::create_directories(dir);
    for (const char* f : {"config.json", "campaign.json", "checkpoint.json"}) fs::copy_file(whole / f, dir / f);
    std::ifstream in(whole / "evaluations.jsonl");
    std::ofstream out(dir / "evaluations.jsonl");
    std::string line;
    for (std::size_t k = 0; k + 20 < lines && std::getline(in, line); ++k) out << line << '\n';
    out.close();
    REQUIRE(testing::run_cli({"resume", dir.string(), "--quiet"}).exit_code == 0);
    CHECK(by_id(dir).size() == reference.size());
    const json f = io::read_json(dir / "final.json");
    CHECK(f["winner"]["label"] == reference_final["winner"]["label"]);
    CHECK(f["probability_winner_better"] == reference_final["probability_winner_better"]);
    fs::remove_all(dir);
  }
  for (std::size_t kill_after : {lines / 10, lines / 2}) {  // inside racing rounds of early and late generations
    const fs::path dir = fresh("race_kill_" + std::to_string(kill_after));
    const pid_t pid = ::fork();
    REQUIRE(pid >= 0);
    if (pid == 0) {
      ::execl(GRANEVO_CLI_PATH, GRANEVO_CLI_PATH, "evolve", config_file.c_str(), "--out", dir.c_str(), "--quiet",
              static_cast<char*>(nullptr));
      ::_exit(127);
    }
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
    CHECK(WIFSIGNALED(status));  // killed, not finished
    const auto before = by_id(dir);
    CHECK(before.size() < reference.size());
    REQUIRE(testing::run_cli({"resume", dir.string(), "--quiet"}).exit_code == 0);
    const auto resumed = by_id(dir);
    CHECK(resumed.size() == reference.size());
    for (const auto& [id, rec] : reference) {
      REQUIRE(resumed.count(id));
      if (rec["kind"] == "evaluation") CHECK(resumed.at(id)["fitness"] == rec["fitness"]);
      if (rec["kind"] == "replicate") CHECK(resumed.at(id)["value"] == rec["value"]);
    }
    for (const auto& [id, rec] : before) CHECK(resumed.at(id) == rec);  // nothing finished was redone
    const json f = io::read_json(dir / "final.json");
    CHECK(f["winner"]["label"] == reference_final["winner"]["label"]);
    CHECK(f["probability_winner_better"] == reference_final["probability_winner_better"]);
    fs::remove_all(dir);
  }
  fs::remove_all(whole);
  fs::remove(config_file);
}

TEST_CASE("a two-objective campaign keeps both quantities and draws the Pareto front", "[unit][campaign]") {
  const fs::path dir = fresh("pareto");
  // Stiffest (surrogate) at the lowest sum of distances is no trade-off (both favour compact
  // shapes); stiffest at the largest sum of distances is one.
  json c = surrogate_config(300);
  c.erase("objective");
  c["objectives"] = {"surrogate-stiffest", "max-sum-dist"};
  c["pareto"] = {{"weight", 0.7}, {"scales", {5e7, 3.0}}};
  c.erase("final_stage");
  const auto s = run_serial(Campaign::create(CampaignConfig::from_json(c), dir));
  CHECK(s.evaluations > 50);
  std::vector<json> ok;
  for (const auto& r : read_ledger(dir / "evaluations.jsonl"))
    if (r["kind"] == "evaluation" && r["status"] == "ok") ok.push_back(r);
  for (const auto& r : ok) {
    REQUIRE(r["quantity2"].is_number());
    // fitness = 0.7 (-E) / 5e7 + 0.3 (-sum) / 3 (both maximised), periodic bound on top.
    const double expected = 0.7 * -r["quantity"].get<double>() / 5e7 + 0.3 * -r["quantity2"].get<double>() / 3.0;
    CHECK(r["fitness"].get<double>() ==
          Approx(geometry::apply_periodic_bound(expected, r["periodic_bound_factor"].get<double>())).epsilon(1e-12));
  }
  const std::string report = io::read_text(dir / "report.md");
  const auto at = report.find("## Pareto front");
  REQUIRE(at != std::string::npos);
  // Every candidate listed on the front is dominated by none.
  std::size_t listed = 0;
  for (const auto& r : ok) {
    if (report.find("| " + r["id"].get<std::string>() + " |", at) == std::string::npos) continue;
    ++listed;
    for (const auto& o : ok)
      CHECK_FALSE((o["quantity"].get<double>() > r["quantity"].get<double>() &&
                   o["quantity2"].get<double>() > r["quantity2"].get<double>()));
  }
  CHECK(listed >= 2);
  fs::remove_all(dir);
}

TEST_CASE("a snapping campaign evaluates multi-contact shapes whose blueprints rebuild them", "[unit][campaign]") {
  const fs::path dir = fresh("snap");
  const json c = {{"objective", "sum-dist"},
                  {"n_spheres", 5},
                  {"seed", 4},
                  {"optimizer", {{"variant", "rank-mu"}, {"sigma0", 0.5}}},
                  {"budget", {{"max_evaluations", 300}}},
                  {"geometry", {{"snap_gap", 0.2}}},
                  {"outputs", {{"plots", false}, {"shapes", false}}}};
  (void)run_serial(Campaign::create(CampaignConfig::from_json(c), dir));
  int snapped = 0;
  for (const auto& r : read_ledger(dir / "evaluations.jsonl")) {
    if (r["kind"] != "evaluation" || !r.value("snapped", false)) continue;
    ++snapped;
    const auto evaluated = r["blueprint"]["angles"].get<std::vector<double>>();
    CHECK(evaluated != r["candidate"].get<std::vector<double>>());
    CHECK(r["descriptors"]["contacts"].get<int>() > r["contacts_before_snap"].get<int>());
    // The recorded centres are the evaluated blueprint's build, and they deconstruct exactly.
    const auto cluster = io::cluster_from_json({{"sphere_radius", r["sphere_radius"]}, {"centers", r["centers"]}});
    CHECK(geometry::deconstruct(cluster).exact);
  }
  CHECK(snapped > 10);
  fs::remove_all(dir);
}

TEST_CASE("under mpirun a racing campaign with a final stage gives the serial result", "[mpi][campaign]") {
  const fs::path base = fresh("race_mpi");
  fs::create_directories(base);
  json c = surrogate_config(150);
  c["geometry"] = {{"snap_gap", 0.15}};
  io::write_json(base / "c.json", c);
  const auto mpi = testing::run_cli({"evolve", (base / "c.json").string(), "--out", (base / "mpi").string(), "--quiet"},
                                    "mpirun --allow-run-as-root --oversubscribe -np 3 ");
  INFO(mpi.err);
  REQUIRE(mpi.exit_code == 0);
  REQUIRE(testing::run_cli({"evolve", (base / "c.json").string(), "--out", (base / "serial").string(), "--quiet"})
              .exit_code == 0);
  const auto a = by_id(base / "mpi"), b = by_id(base / "serial");
  CHECK(a.size() == b.size());
  for (const auto& [id, r] : b) {
    REQUIRE(a.count(id));
    if (r["kind"] == "replicate") CHECK(a.at(id)["value"] == r["value"]);
    if (r["kind"] == "evaluation") CHECK(a.at(id)["fitness"] == r["fitness"]);
  }
  const json fa = io::read_json(base / "mpi" / "final.json"), fb = io::read_json(base / "serial" / "final.json");
  CHECK(fa["winner"]["angles"] == fb["winner"]["angles"]);
  CHECK(fa["probability_winner_better_shrunk"] == fb["probability_winner_better_shrunk"]);
  fs::remove_all(base);
}

TEST_CASE("a DEM campaign records every quantity of its runs: peak, dilatancy, packing fraction", "[dem][campaign]") {
  // Two trimers of 100 clumps compressed to 4 % (the full protocol, chosen because the first
  // objective needs the peak): ~5 core-s each.
  const fs::path dir = fresh("dem_quantities");
  const json c = {{"objectives", {"strongest", "loosest"}},
                  {"n_spheres", 3},
                  {"seed", 4},
                  {"initial_angles", {0.0, 0.0, 1.6, 0.0}},
                  {"optimizer", {{"variant", "rank-mu"}, {"lambda", 2}, {"sigma0", 0.05}}},
                  {"budget", {{"max_evaluations", 2}}},
                  {"triaxial", {{"particles", {{"count", 100}}}}},
                  {"outputs", {{"plots", false}, {"shapes", false}}}};
  const CampaignConfig config = CampaignConfig::from_json(c);
  REQUIRE(config.triaxial["preset"] == "full");
  (void)run_serial(Campaign::create(config, dir));
  int evaluations = 0;
  for (const auto& r : read_ledger(dir / "evaluations.jsonl")) {
    if (r["kind"] == "replicate") {
      INFO(r.dump());
      REQUIRE(r["status"] == "ok");
      const json& d = r["details"];
      CHECK(d["youngs_modulus_Pa"].get<double>() == r["value"].get<double>());
      CHECK(d["final_strain"].get<double>() > 0.035);  // the full test ran to 4 %
      // Physical bands at 85 kPa confinement: a peak deviator of 0.2-5 x the confining stress,
      // a packing fraction of a granular packing, a volumetric strain at the peak of a few %.
      CHECK(d["peak_deviator_Pa"].get<double>() > 0.2 * 85e3);
      CHECK(d["peak_deviator_Pa"].get<double>() < 5 * 85e3);
      CHECK(d["packing_fraction"].get<double>() > 0.35);
      CHECK(d["packing_fraction"].get<double>() < 0.75);
      CHECK(std::abs(d["volumetric_strain_at_peak"].get<double>()) < 0.1);
    }
    if (r["kind"] != "evaluation") continue;
    ++evaluations;
    REQUIRE(r["status"] == "ok");
    CHECK(r["quantity"].get<double>() == r["quantities"]["peak_deviator_Pa"]["mean"].get<double>());
    CHECK(r["quantity2"].get<double>() == r["quantities"]["packing_fraction"]["mean"].get<double>());
    CHECK(r["quantities"].contains("youngs_modulus_Pa"));
    CHECK(r["quantities"].contains("volumetric_strain_at_peak"));
    // fitness = 0.5 (-peak) / 1e5 + 0.5 phi / 0.5 (default scales).
    const double expected = 0.5 * -r["quantity"].get<double>() / 1e5 + 0.5 * r["quantity2"].get<double>() / 0.5;
    CHECK(r["fitness"].get<double>() == Approx(expected).epsilon(1e-12));
  }
  CHECK(evaluations == 2);
  CHECK(io::read_text(dir / "report.md").find("## Pareto front") != std::string::npos);
  fs::remove_all(dir);
}
