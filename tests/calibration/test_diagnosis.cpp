// End-to-end tests of calibration and diagnosis against the analytic TEST DOUBLE in
// analytic_simulator.hpp (not the DEM engine): they check the statistics and the decision
// logic with effects whose truth the test knows.
#include <catch2/catch.hpp>

#include "analytic_simulator.hpp"
#include "granevo/calibration/diagnosis.hpp"

using namespace granevo;
using namespace granevo::calibration;

namespace {

// The exhaustive strategy (every candidate calibrated with the minimiser); the staged one
// has its own tests (test_staged_diagnosis.cpp).
DiagnosisOptions options() {
  DiagnosisOptions o;
  o.strategy = DiagnosisStrategy::Exhaustive;
  o.calibration.evaluation.seeds = {1, 2, 3, 4, 5, 6};
  o.calibration.budget = 30;
  return o;
}

const RankedEffect& ranked(const Diagnosis& d, const std::string& name) {
  for (const auto& r : d.selection.ranking)
    if (r.effect == name) return r;
  FAIL("no " << name);
  return d.selection.ranking.front();
}

}  // namespace

TEST_CASE("evaluate_model survives failed replicates and reports too many", "[unit][calibration]") {
  testing::AnalyticSimulator sim;
  const Dataset data = testing::synthetic_dataset(sim, {}, true);
  EvaluationOptions o;
  sim.failing_seeds = {2};
  const ModelEvaluation ok = evaluate_model(sim, data, {}, o);
  CHECK(ok.ok);
  CHECK(ok.failed_replicates == 8);
  CHECK(ok.comparison.experiments[0].n_replicates == 5);
  CHECK(ok.core_seconds == Approx(40.0));
  sim.failing_seeds = {1, 2, 3, 4, 5};
  const ModelEvaluation bad = evaluate_model(sim, data, {}, o);
  CHECK_FALSE(bad.ok);
  CHECK(bad.message.find("exp0: 1 of 6 replicates succeeded, need 2 (seed 1: deliberate failure)") != std::string::npos);
  o.seeds = {1, 1};
  CHECK_THROWS_WITH(evaluate_model(sim, data, {}, o), Catch::Contains("evaluation.seeds"));
}

TEST_CASE("calibration recovers a hidden parameter and the error falls", "[unit][calibration]") {
  testing::AnalyticSimulator sim;
  const ModelSpec truth = ModelSpec{}.with({"strengthening", {{"ratio", 0.3}}});
  const Dataset data = testing::synthetic_dataset(sim, truth, true);
  const auto effects = testing::analytic_effects();
  CalibrationOptions o;
  o.budget = 30;
  const CalibrationResult r = calibrate(sim, data, {}, {effects[1]}, testing::compass_search, o);
  REQUIRE(r.ok);
  REQUIRE(r.best_values.size() == 1);
  CHECK(r.best_values[0] == Approx(0.3).margin(0.08));
  CHECK(r.model.find("strengthening")->parameters.at("ratio") == r.best_values[0]);
  CHECK(r.evaluations <= 30);
  CHECK(r.evaluations >= 20);
  CHECK(r.after.comparison.stress_rmse_rel < 0.5 * r.before.comparison.stress_rmse_rel);
  // The best-so-far column never rises and ends at the result.
  for (std::size_t i = 1; i < r.history.size(); ++i) CHECK(r.history[i].best_misfit <= r.history[i - 1].best_misfit);
  CHECK(r.history.back().best_misfit == r.after.comparison.misfit.neg2_log_likelihood);
  CHECK(r.history.front().values[0] == 0.0);  // starts with the effect off
  const auto j = to_json(r);
  CHECK(j["history"].size() == r.history.size());
  CHECK(j["model"]["effects"][0]["name"] == "strengthening");
}

TEST_CASE("diagnosis finds a hidden strengthening effect", "[unit][calibration]") {
  testing::AnalyticSimulator sim;
  const Dataset data = testing::synthetic_dataset(sim, ModelSpec{}.with({"strengthening", {{"ratio", 0.3}}}), true);
  const Diagnosis d = diagnose(sim, data, {}, testing::analytic_effects(), testing::compass_search, options());
  REQUIRE(d.ok);
  INFO(d.selection.verdict.statement);
  CHECK(d.selection.ranking[0].effect == "strengthening");
  CHECK(d.selection.verdict.resolved);
  CHECK(d.selection.verdict.effect == "strengthening");
  const auto& best = d.selection.ranking[0];
  CHECK(best.error_after < 0.5 * best.error_before);
  CHECK(best.parameters.at("ratio") == Approx(0.3).margin(0.08));
  CHECK(best.delta_criterion > 50.0);
  // Where the base model failed, in words: strength under-predicted, growing with strain.
  const auto& said = d.failures.statements;
  CHECK(std::any_of(said.begin(), said.end(), [](const std::string& s) {
    return s.rfind("the peak deviator stress is under-predicted by", 0) == 0;
  }));
  CHECK(std::any_of(said.begin(), said.end(), [](const std::string& s) {
    return s.rfind("the deviator stress is under-predicted, increasingly with axial strain", 0) == 0;
  }));
  const auto j = to_json(d);
  CHECK(j["status"] == "ok");
  CHECK(j["ranking"][0]["effect"] == "strengthening");
  for (const char* key : {"effect", "parameters", "error_before", "error_after", "criterion"})
    CHECK(j["ranking"][0].contains(key));
  // The small-strain modulus error is reported beside the stress error (RMS over experiments).
  REQUIRE(best.modulus_error_before);
  REQUIRE(best.modulus_error_after);
  CHECK(*best.modulus_error_before == Approx(d.selection.baseline.modulus_rmse_rel.value()));
  CHECK(j["ranking"][0]["modulus_error_before"].is_number());
  CHECK(j["baseline"]["fit"]["modulus_rmse_rel"].is_number());
  CHECK(j["verdict"]["resolved"] == true);
  CHECK(j["failures"].contains("trends"));
}

TEST_CASE("diagnosis finds a hidden effect seen only in volumetric strain", "[unit][calibration]") {
  testing::AnalyticSimulator sim;
  const ModelSpec truth = ModelSpec{}.with({"dilatancy", {{"rate", 8.0}}});
  const Dataset data = testing::synthetic_dataset(sim, truth, true);
  const Diagnosis d = diagnose(sim, data, {}, testing::analytic_effects(), testing::compass_search, options());
  REQUIRE(d.ok);
  INFO(d.selection.verdict.statement);
  CHECK(d.selection.ranking[0].effect == "dilatancy");
  CHECK(d.selection.verdict.resolved);
  CHECK(ranked(d, "dilatancy").parameters.at("rate") == Approx(8.0).margin(2.0));
  REQUIRE(ranked(d, "dilatancy").volumetric_error_after);
  CHECK(*ranked(d, "dilatancy").volumetric_error_after < 0.5 * *ranked(d, "dilatancy").volumetric_error_before);
  CHECK(d.selection.verdict.statement.find("the volumetric-strain RMSE from") != std::string::npos);

  // Without volumetric strain in the data the same truth cannot be found: none resolved,
  // and volumetric strain is the measurement recommended.
  const Dataset blind = testing::synthetic_dataset(sim, truth, false);
  const Diagnosis b = diagnose(sim, blind, {}, testing::analytic_effects(), testing::compass_search, options());
  REQUIRE(b.ok);
  INFO(b.selection.verdict.statement);
  CHECK_FALSE(b.selection.verdict.resolved);
  const auto& recs = b.selection.verdict.recommendations;
  CHECK(std::any_of(recs.begin(), recs.end(), [](const auto& r) { return r.measurement == "volumetric_strain"; }));
}

TEST_CASE("diagnosis of data without a hidden effect resolves none", "[unit][calibration]") {
  testing::AnalyticSimulator sim;
  for (std::uint64_t base_seed : {200000ULL, 300000ULL, 400000ULL}) {
    const Dataset data = testing::synthetic_dataset(sim, {}, true, 300.0, base_seed);
    const Diagnosis d = diagnose(sim, data, {}, testing::analytic_effects(), testing::compass_search, options());
    REQUIRE(d.ok);
    INFO(d.selection.verdict.statement);
    CHECK_FALSE(d.selection.verdict.resolved);
    CHECK(d.selection.verdict.statement.find("No effect is resolved") == 0);
    for (const auto& r : d.selection.ranking) CHECK(r.delta_criterion < 10.0);
    CHECK(d.failures.statements.empty());  // no systematic trend named in pure noise
  }
}

TEST_CASE("a candidate already in the model or one that throws is a failed entry", "[unit][calibration]") {
  class Throwing : public testing::AnalyticSimulator {
  public:
    Simulation simulate(const Experiment& x, const ModelSpec& m, const std::vector<std::uint64_t>& seeds) override {
      if (m.find("dilatancy")) throw InputError("model.effects", "unknown to this engine", "dilatancy");
      return AnalyticSimulator::simulate(x, m, seeds);
    }
  } sim;
  const Dataset data = testing::synthetic_dataset(sim, {}, true);
  const ModelSpec base = ModelSpec{}.with({"stiffening", {{"factor", 0.0}}});
  const Diagnosis d = diagnose(sim, data, base, testing::analytic_effects(), testing::compass_search, options());
  REQUIRE(d.ok);
  CHECK_FALSE(ranked(d, "stiffening").ok);
  CHECK(ranked(d, "stiffening").message == "already in the base model");
  CHECK_FALSE(ranked(d, "dilatancy").ok);
  CHECK(ranked(d, "dilatancy").message.find("unknown to this engine") != std::string::npos);
  CHECK(d.selection.ranking.back().criterion == std::numeric_limits<double>::infinity());
  DiagnosisOptions o = options();
  o.calibration.evaluation.min_replicates = 1;
  CHECK_THROWS_WITH(diagnose(sim, data, {}, testing::analytic_effects(), testing::compass_search, o),
                    Catch::Contains("min_replicates"));
}

TEST_CASE("the box penalty clamps points and grows outside the box", "[unit][calibration]") {
  std::vector<std::vector<double>> seen;
  const BatchObjective f = [&](const std::vector<std::vector<double>>& xs) {
    seen = xs;
    std::vector<double> out;
    for (const auto& x : xs) out.push_back(x[0] + x[1]);
    return out;
  };
  const auto g = with_box_penalty(f, 100.0);
  const auto v = g({{0.5, 0.25}, {-0.1, 1.2}});
  CHECK(v[0] == Approx(0.75));
  CHECK(v[1] == Approx(0.0 + 1.0 + 100.0 * (0.01 + 0.04)));
  CHECK(seen[1] == std::vector<double>{0.0, 1.0});
}

TEST_CASE("an effect without parameters is a switch, evaluated once and charged nothing", "[unit][calibration]") {
  testing::AnalyticSimulator sim;
  const Dataset data = testing::synthetic_dataset(sim, ModelSpec{}.with({"dilatancy", {{"rate", 8.0}}}), true);
  EffectDescription on;
  on.name = "dilatancy";  // the analytic double reads a missing rate as 0: an effect that does nothing
  on.description = "switch";
  on.fragment = "x.liggghts";
  CalibrationOptions o;
  const CalibrationResult r = calibrate(sim, data, {}, {on}, testing::compass_search, o);
  REQUIRE(r.ok);
  CHECK(r.evaluations == 1);
  CHECK(r.best_values.empty());
  REQUIRE(r.model.find("dilatancy"));
  CHECK(r.model.find("dilatancy")->parameters.empty());
  CHECK(r.after.comparison.misfit.chi2 == Approx(r.before.comparison.misfit.chi2));
}
