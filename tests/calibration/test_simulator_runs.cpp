// The calibration simulator on the run service: batched evaluation equals one-by-one, a
// replicate with a bad packing is replaced by the next derived seed, and a diagnosis killed
// with SIGKILL and resumed from its ledger ends exactly as an uninterrupted one, each run
// once. The engine here is the analytic double of engine_double.hpp (unit: no LIGGGHTS run);
// the [mpi] CLI tests do the same on the engine.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>

#include "analytic_simulator.hpp"
#include "engine_double.hpp"
#include "granevo/calibration/liggghts_simulator.hpp"
#include "granevo/calibration/minimiser.hpp"
#include "granevo/runs/ledger.hpp"

using namespace granevo;
using namespace granevo::calibration;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

fs::path scratch(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("granevo_simruns_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

struct Rig {
  std::shared_ptr<testing::EngineDouble> engine = std::make_shared<testing::EngineDouble>();
  std::unique_ptr<runs::Scheduler> scheduler;
  std::shared_ptr<runs::RunService> service;
  std::unique_ptr<LiggghtsSimulator> sim;
  Rig(const fs::path& dir, int threads = 1, const fs::path& ledger = {}) {
    scheduler = std::make_unique<runs::ThreadScheduler>(threads);
    service = std::make_shared<runs::RunService>(*scheduler, runs::RunServiceOptions{ledger});
    LiggghtsSimulatorOptions o;
    o.work_dir = dir / "runs";
    o.service = service;
    o.executor = engine;
    sim = std::make_unique<LiggghtsSimulator>(load_effect_library(), o);
  }
};

Dataset make_dataset(const fs::path& dir) {
  Rig rig(dir / "lab");
  const ModelSpec truth = ModelSpec{}.with({"friction", {{"coefficient", 0.45}}});
  return testing::double_dataset([&](const Experiment& x, std::uint64_t seed) {
    const Simulation s = rig.sim->simulate(x, truth, {seed});
    REQUIRE(s.replicates.size() == 1);
    Curve c;
    for (double eps : x.curve.axial_strain) {
      c.axial_strain.push_back(eps);
      c.axial_stress_Pa.push_back(*interpolate(s.replicates[0].axial_strain, s.replicates[0].axial_stress_Pa, eps));
      c.volumetric_strain.push_back(*interpolate(s.replicates[0].axial_strain, s.replicates[0].volumetric_strain, eps));
    }
    return c;
  });
}

void check_same(const ModelEvaluation& a, const ModelEvaluation& b) {
  REQUIRE(a.ok == b.ok);
  CHECK(a.message == b.message);
  CHECK(a.failed_replicates == b.failed_replicates);
  if (!a.ok) return;
  CHECK(to_json(a).dump() == to_json(b).dump());
  REQUIRE(a.bands.size() == b.bands.size());
  for (std::size_t i = 0; i < a.bands.size(); ++i) CHECK(a.bands[i].stress_mean_Pa == b.bands[i].stress_mean_Pa);
}

}  // namespace

TEST_CASE("evaluate_models equals evaluate_model one by one (default simulate_batch)", "[unit][calibration]") {
  testing::AnalyticSimulator sim;
  const Dataset data = testing::synthetic_dataset(sim, ModelSpec{}.with({"stiffening", {{"factor", 0.2}}}), true);
  std::vector<ModelSpec> models;
  for (double f : {0.0, 0.1, 0.2, 0.4}) models.push_back(ModelSpec{}.with({"stiffening", {{"factor", f}}}));
  EvaluationOptions o;
  o.seeds = {1, 2, 3, 4};
  const auto batch = evaluate_models(sim, data, models, o);
  REQUIRE(batch.size() == models.size());
  for (std::size_t m = 0; m < models.size(); ++m) check_same(batch[m], evaluate_model(sim, data, models[m], o));
  // Per-model options: the same model on other seeds.
  const auto mixed = evaluate_models(sim, data, {EvaluationRequest{models[1], o}, EvaluationRequest{models[1], [] {
                                                   EvaluationOptions v;
                                                   v.seeds = {7, 8, 9};
                                                   return v;
                                                 }()}});
  CHECK(mixed[0].comparison.misfit.neg2_log_likelihood == batch[1].comparison.misfit.neg2_log_likelihood);
  CHECK(mixed[1].comparison.misfit.neg2_log_likelihood != batch[1].comparison.misfit.neg2_log_likelihood);
}

TEST_CASE("the LIGGGHTS simulator runs a whole batch of models as one batch, equal to one by one", "[unit][calibration]") {
  const fs::path dir = scratch("batch");
  const Dataset data = make_dataset(dir);
  std::vector<ModelSpec> models{ModelSpec{}};
  for (double mu : {0.3, 0.45, 0.6}) models.push_back(ModelSpec{}.with({"friction", {{"coefficient", mu}}}));
  models.push_back(ModelSpec{}.with({"tangential_stiffness_ratio", {{"ratio", 0.4}}}));
  EvaluationOptions o;
  o.seeds = {1, 2, 3};

  Rig batched(dir, 2);
  const auto batch = evaluate_models(*batched.sim, data, models, o);
  CHECK(batched.service->counters().batches == 1);  // 5 models x 3 experiments x 3 seeds in one batch
  CHECK(batched.engine->calls == 45);
  Rig single(dir, 1);
  for (std::size_t m = 0; m < models.size(); ++m) {
    INFO("model " << m);
    check_same(batch[m], evaluate_model(*single.sim, data, models[m], o));
  }
  CHECK(single.engine->calls == 45);
  // The hidden friction is the best of the batch.
  CHECK(batch[2].comparison.misfit.neg2_log_likelihood < batch[0].comparison.misfit.neg2_log_likelihood);
  CHECK(batch[2].comparison.misfit.neg2_log_likelihood < batch[1].comparison.misfit.neg2_log_likelihood);
  // A model the simulator rejects is a failed entry; the rest of the batch is still evaluated.
  ModelSpec bad;
  bad.effects.push_back({"no_such_effect", {}});
  const auto with_bad = evaluate_models(*batched.sim, data, {models[2], bad, models[0]}, o);
  CHECK(with_bad[0].ok);
  CHECK_FALSE(with_bad[1].ok);
  CHECK_THAT(with_bad[1].message, Catch::Contains("no_such_effect"));
  CHECK(with_bad[2].comparison.misfit.neg2_log_likelihood == batch[0].comparison.misfit.neg2_log_likelihood);
  CHECK(batched.engine->calls == 45);  // all from the service's memory
  fs::remove_all(dir);
}

TEST_CASE("a replicate whose packing failed is replaced by the next derived seed and listed", "[unit][calibration]") {
  const fs::path dir = scratch("replace");
  const Dataset data = make_dataset(dir);
  const Experiment& x = data.experiments[1];
  const std::uint64_t s2 = seeds::for_experiment(x.id, 2);
  const std::uint64_t r1 = seeds::replacement(s2, 1);

  Rig rig(dir);
  rig.engine->failing_engine_seeds = {s2};
  const Simulation sim = rig.sim->simulate(x, {}, {1, 2, 3});
  REQUIRE(sim.replicates.size() == 3);
  CHECK(sim.failures.empty());
  CHECK(sim.seeds == std::vector<std::uint64_t>{1, 2, 3});
  REQUIRE(sim.replacements.size() == 1);
  const auto& rep = sim.replacements[0];
  CHECK(rep.experiment == x.id);
  CHECK(rep.seed == 2);
  CHECK(rep.attempt == 1);
  CHECK(rep.failed_engine_seed == s2);
  CHECK(rep.engine_seed == r1);
  CHECK(rep.ok);
  CHECK_THAT(rep.reason, Catch::Contains("confining stress was not reached"));
  CHECK(rig.sim->counters().replacements == 1);
  // The replacement is the packing of the replacement seed: the same curve as that seed's run.
  Rig clean(dir);
  const auto direct = runs::triaxial_result(clean.engine->execute(
      runs::TriaxialRun{LiggghtsSimulator::particle_for(x), clean.sim->protocol_for(x, {}), r1, dir / "direct", 0.0, {}, true}.job("r1")));
  const Curve expected = loading_curve(direct.curve.axial_strain, direct.curve.axial_stress_Pa, direct.curve.volumetric_strain,
                                       direct.curve.phase);
  CHECK(sim.replicates[1].axial_stress_Pa == expected.axial_stress_Pa);
  // ModelEvaluation and its JSON list the replacement.
  EvaluationOptions o;
  o.seeds = {1, 2, 3};
  const ModelEvaluation ev = evaluate_model(*rig.sim, data, {}, o);
  REQUIRE(ev.ok);
  CHECK(ev.failed_replicates == 0);
  REQUIRE(ev.replacements.size() == 1);
  CHECK(to_json(ev)["replaced_replicates"][0]["engine_seed"] == r1);
  CHECK_THAT(replacements_text(ev.replacements), Catch::Contains(x.id + " replicate 2: engine seed " + std::to_string(s2)));

  // Replacements that fail too: the next one, up to max_replacements, then a failed replicate.
  Rig stubborn(dir);
  stubborn.engine->failing_engine_seeds = {s2, r1, seeds::replacement(s2, 2)};
  const Simulation twice = stubborn.sim->simulate(x, {}, {1, 2, 3});
  CHECK(twice.replicates.size() == 2);
  REQUIRE(twice.failures.size() == 1);
  CHECK(twice.failures[0].seed == 2);
  CHECK_THAT(twice.failures[0].message, Catch::Contains("after 2 replacement seeds"));
  REQUIRE(twice.replacements.size() == 2);
  CHECK_FALSE(twice.replacements[0].ok);
  CHECK(twice.replacements[1].failed_engine_seed == r1);
  fs::remove_all(dir);
}

TEST_CASE("a diagnosis killed with SIGKILL and resumed from its ledger equals an uninterrupted one, each run once",
          "[unit][calibration]") {
  const fs::path dir = scratch("resume");
  const Dataset data = make_dataset(dir);
  const EffectLibrary library = load_effect_library();
  std::vector<EffectDescription> candidates{library.get("friction"), library.get("tangential_stiffness_ratio"),
                                            library.get("damping")};
  DiagnosisOptions o;
  o.calibration.evaluation.seeds = {1, 2};
  o.validation_seeds = {3, 4};
  o.calibration.budget = 4;
  MinimiserOptions mo;
  mo.kind = MinimiserKind::Line;
  const Minimiser minimiser = make_minimiser(mo);
  auto diagnosis_json = [&](Rig& rig) {
    return to_json(diagnose(*rig.sim, data, {}, candidates, minimiser, o)).dump();
  };

  Rig reference(dir / "reference");
  const std::string uninterrupted = diagnosis_json(reference);
  const int total_runs = reference.engine->calls;
  INFO("runs of the uninterrupted diagnosis: " << total_runs);
  REQUIRE(total_runs > 20);

  const fs::path ledger = dir / "killed" / "runs.jsonl";
  for (const int kill_after : {1, total_runs / 2, total_runs - 1}) {
    fs::remove_all(dir / "killed");
    const pid_t child = ::fork();
    REQUIRE(child >= 0);
    if (child == 0) {  // the diagnosis, killed (SIGKILL, no clean-up) after its k-th run is on disk
      Rig rig(dir / "killed", 1, ledger);
      int executed = 0;
      rig.service->set_on_run([&](const runs::RunEvent& e) {
        if (e.source == runs::RunProgress::Source::Executed && ++executed == kill_after) ::raise(SIGKILL);
      });
      (void)diagnosis_json(rig);
      ::_exit(3);  // not reached
    }
    int status = 0;
    REQUIRE(::waitpid(child, &status, 0) == child);
    REQUIRE(WIFSIGNALED(status));
    CHECK(WTERMSIG(status) == SIGKILL);
    CHECK(runs::read_ledger(ledger).size() == static_cast<std::size_t>(kill_after));

    Rig resumed(dir / "killed", 1, ledger);
    CHECK(resumed.service->ledger_runs_at_open() == static_cast<std::size_t>(kill_after));
    CHECK(diagnosis_json(resumed) == uninterrupted);
    CHECK(resumed.engine->calls == total_runs - kill_after);  // nothing finished is run again
    CHECK(resumed.sim->counters().runs == reference.sim->counters().runs);
    CHECK(resumed.sim->counters().core_seconds == Approx(reference.sim->counters().core_seconds));
    CHECK(runs::read_ledger(ledger).size() == static_cast<std::size_t>(total_runs));
  }
  fs::remove_all(dir);
}
