// The staged diagnosis against the analytic TEST DOUBLE (analytic_simulator.hpp, not the DEM
// engine): the same verdicts as the exhaustive strategy for far fewer runs, candidates stopped
// at screening listed with their bound, pairs when two effects are hidden, and no confident
// wrong winner when the truth is not a candidate.
#include <catch2/catch.hpp>

#include "analytic_simulator.hpp"
#include "granevo/calibration/diagnosis.hpp"

using namespace granevo;
using namespace granevo::calibration;

namespace {

DiagnosisOptions staged() {
  DiagnosisOptions o;
  o.strategy = DiagnosisStrategy::Staged;
  o.calibration.evaluation.seeds = {1, 2, 3, 4};
  o.validation_seeds = {5, 6, 7, 8};
  return o;
}

DiagnosisOptions exhaustive() {
  DiagnosisOptions o = staged();
  o.strategy = DiagnosisStrategy::Exhaustive;
  o.calibration.budget = 8;
  return o;
}

MinimiserResult never_called(const BatchObjective&, const std::vector<double>&, int) {
  FAIL("the staged strategy does not use the minimiser");
  return {};
}

const RankedEffect& ranked(const Diagnosis& d, const std::string& name) {
  for (const auto& r : d.selection.ranking)
    if (r.effect == name) return r;
  FAIL("no " << name);
  return d.selection.ranking.front();
}

void no_confident_wrong_winner(const Diagnosis& d, const std::string& truth) {
  INFO(d.selection.verdict.statement);
  if (d.selection.verdict.resolved) CHECK(d.selection.verdict.effect == truth);
  for (const auto& r : d.selection.ranking)
    if (d.selection.verdict.resolved && r.effect == d.selection.verdict.effect) {
      CHECK_FALSE(r.raises_stress_error);
      CHECK_FALSE(r.raises_modulus_error);
      CHECK(r.leaves.empty());
    }
}

}  // namespace

TEST_CASE("the staged diagnosis finds a hidden effect with the exhaustive verdict for far fewer runs", "[unit][calibration]") {
  testing::AnalyticSimulator sim;
  const Dataset data = testing::synthetic_dataset(sim, ModelSpec{}.with({"strengthening", {{"ratio", 0.3}}}), true);
  sim.runs = 0;
  const Diagnosis full = diagnose(sim, data, {}, testing::analytic_effects(), testing::compass_search, exhaustive());
  const long full_runs = sim.runs;
  sim.runs = 0;
  const Diagnosis d = diagnose(sim, data, {}, testing::analytic_effects(), never_called, staged());
  const long staged_runs = sim.runs;
  REQUIRE(full.ok);
  REQUIRE(d.ok);
  INFO(d.selection.verdict.statement);
  CHECK(full.selection.verdict.resolved);
  CHECK(d.selection.verdict.resolved);
  CHECK(d.selection.verdict.effect == full.selection.verdict.effect);
  CHECK(d.selection.verdict.effect == "strengthening");
  CHECK(ranked(d, "strengthening").parameters.at("ratio") == Approx(0.3).margin(0.06));
  WARN("analytic hidden strengthening: exhaustive " << full_runs << " runs, staged " << staged_runs << " runs");
  CHECK(staged_runs * 3 < full_runs);
  CHECK(d.runs == staged_runs);
  // The forecast after screening: the refinement's stopping rule on the screening's predictions.
  REQUIRE(d.forecast.made);
  WARN("forecast " << d.forecast.runs << " runs (refine " << d.forecast.refined.size() << ", pairs " << d.forecast.pairs
                   << "), spent " << d.runs);
  CHECK(d.forecast.refined.front() == "strengthening");
  CHECK_FALSE(d.forecast.pairs);
  CHECK(d.forecast.runs_done < d.forecast.runs);
  CHECK(std::abs(d.forecast.runs - d.runs) <= 0.3 * d.runs);
  // The others were stopped at screening, each with its bound and the reason.
  int screened_out = 0;
  for (const auto& r : d.selection.ranking)
    if (r.status == "screened_out") {
      ++screened_out;
      REQUIRE(r.optimistic_delta);
      CHECK(*r.optimistic_delta < ranked(d, "strengthening").delta_criterion - 6.0);
      CHECK(r.message.find("stopped at screening") == 0);
    }
  CHECK(screened_out >= 2);
  const auto j = to_json(d);
  CHECK(j["strategy"] == "staged");
  CHECK(j["screening"]["candidates"].size() == 4);
  CHECK(j["screening"]["design"]["experiments"].size() == 6);  // 3 pressures x 2 shapes of 8
  CHECK(j["stages"].size() >= 5);
  CHECK(j["ranking"][0]["stage"] == "fitted");
}

TEST_CASE("the staged diagnosis sees an effect in volumetric strain only, and not without it", "[unit][calibration]") {
  testing::AnalyticSimulator sim;
  const ModelSpec truth = ModelSpec{}.with({"dilatancy", {{"rate", 8.0}}});
  const Diagnosis d = diagnose(sim, testing::synthetic_dataset(sim, truth, true), {}, testing::analytic_effects(), never_called, staged());
  REQUIRE(d.ok);
  INFO(d.selection.verdict.statement);
  CHECK(d.selection.verdict.resolved);
  CHECK(d.selection.verdict.effect == "dilatancy");
  CHECK(ranked(d, "dilatancy").parameters.at("rate") == Approx(8.0).margin(2.0));
  const Diagnosis b = diagnose(sim, testing::synthetic_dataset(sim, truth, false), {}, testing::analytic_effects(), never_called, staged());
  REQUIRE(b.ok);
  INFO(b.selection.verdict.statement);
  CHECK_FALSE(b.selection.verdict.resolved);
  const auto& recs = b.selection.verdict.recommendations;
  CHECK(std::any_of(recs.begin(), recs.end(), [](const auto& r) { return r.measurement == "volumetric_strain"; }));
}

TEST_CASE("the staged diagnosis of data without a hidden effect resolves none", "[unit][calibration]") {
  testing::AnalyticSimulator sim;
  for (std::uint64_t base_seed : {200000ULL, 300000ULL, 400000ULL, 500000ULL}) {
    const Dataset data = testing::synthetic_dataset(sim, {}, true, 300.0, base_seed);
    sim.runs = 0;
    const Diagnosis d = diagnose(sim, data, {}, testing::analytic_effects(), never_called, staged());
    REQUIRE(d.ok);
    INFO(d.selection.verdict.statement);
    CHECK_FALSE(d.selection.verdict.resolved);
    CHECK(d.selection.verdict.statement.find("No effect is resolved") == 0);
    for (const auto& r : d.selection.ranking)
      if (r.ok) CHECK(r.delta_criterion < 10.0);
    WARN("no hidden effect (" << base_seed << "): " << sim.runs << " runs, verdict " << d.selection.verdict.kind);
  }
}

TEST_CASE("the staged diagnosis carries a response over from smaller, noisier screening packings", "[unit][calibration]") {
  testing::AnalyticSimulator sim;
  sim.size_effects = true;  // screening packings (100 of 300) are noisier and 10 % stiffer
  sim.repacking_effects = {"stiffening", "pressure_stiffening"};
  const Dataset data = testing::synthetic_dataset(sim, ModelSpec{}.with({"stiffening", {{"factor", 0.8}}}), true);
  const Diagnosis d = diagnose(sim, data, {}, testing::analytic_effects(), never_called, staged());
  REQUIRE(d.ok);
  INFO(d.selection.verdict.statement);
  CHECK(d.screening_design["experiments"][0]["n_particles"] == 100);
  CHECK(ranked(d, "stiffening").status == "fitted");
  CHECK(d.selection.ranking[0].effect == "stiffening");
  CHECK(ranked(d, "stiffening").parameters.at("factor") == Approx(0.8).margin(0.15));
  no_confident_wrong_winner(d, "stiffening");
  // The repacking effect decorrelates the same-seed runs; the strengthening acts on the same packing.
  double rho_stiff = 0.0, rho_strong = 0.0;
  for (const auto& s : d.screening) {
    if (s.effect == "stiffening") rho_stiff = s.decorrelation;
    if (s.effect == "strengthening") rho_strong = s.decorrelation;
  }
  CHECK(rho_stiff > 0.3);
  CHECK(rho_strong < 0.1);
}

TEST_CASE("the screening packings are ones every screened candidate can run", "[unit][calibration]") {
  // As the engine refuses 64 polydisperse trimers (lateral plates under 1.25 of the largest
  // sphere's diameter) where it takes 64 monodisperse ones: here 'stiffening' at any value
  // needs 130 particles. The screening design must be sized for it, not for the base model
  // alone (else every screening run of that candidate fails and it is never screened).
  struct Picky : testing::AnalyticSimulator {
    std::string check(const Experiment& e, const ModelSpec& m) override {
      return m.find("stiffening") && e.n_particles < 130 ? "too few particles for stiffening" : "";
    }
  } sim;
  sim.size_effects = true;
  const Dataset data = testing::synthetic_dataset(sim, ModelSpec{}.with({"stiffening", {{"factor", 0.8}}}), true);
  const Diagnosis d = diagnose(sim, data, {}, testing::analytic_effects(), never_called, staged());
  REQUIRE(d.ok);
  INFO(d.selection.verdict.statement);
  for (const auto& e : d.screening_design["experiments"]) {
    CHECK(e["n_particles"].get<int>() >= 130);
    CHECK(e["n_particles"].get<int>() < 150);  // the smallest that passes, found in steps of 3 %
  }
  CHECK(ranked(d, "stiffening").status == "fitted");
  CHECK(d.selection.ranking[0].effect == "stiffening");
  const RunCostModel cost = [](const Experiment& e, const ModelSpec&) { return 0.01 * e.n_particles; };
  const DiagnosisPlan plan = plan_diagnosis(sim, data, {}, testing::analytic_effects(), staged(), cost, 2);
  CHECK(plan.screening_design["experiments"] == d.screening_design["experiments"]);
}

TEST_CASE("the staged diagnosis names a pair when two effects are hidden", "[unit][calibration]") {
  testing::AnalyticSimulator sim;
  const ModelSpec truth = ModelSpec{}.with({"strengthening", {{"ratio", 0.4}}}).with({"dilatancy", {{"rate", 8.0}}});
  const Dataset data = testing::synthetic_dataset(sim, truth, true);
  const Diagnosis d = diagnose(sim, data, {}, testing::analytic_effects(), never_called, staged());
  REQUIRE(d.ok);
  INFO(d.selection.verdict.statement);
  CHECK(d.selection.verdict.resolved);
  CHECK((d.selection.verdict.effect == "strengthening+dilatancy" || d.selection.verdict.effect == "dilatancy+strengthening"));
  const RankedEffect& pair = d.selection.ranking.front();
  CHECK(pair.effects.size() == 2);
  CHECK(pair.leaves.empty());
  // Either effect alone leaves experiments beyond noise.
  for (const auto& r : d.selection.ranking)
    if (r.ok && r.effects.size() == 1 && (r.effect == "strengthening" || r.effect == "dilatancy")) CHECK_FALSE(r.leaves.empty());
}

TEST_CASE("with the truth outside the candidates no winner is claimed that raises an error", "[unit][calibration]") {
  // A pressure-dependent modulus (amplitude 0.8, exponent 2) with only the strengthening and
  // dilatancy candidates: neither explains it.
  testing::AnalyticSimulator sim;
  const ModelSpec truth = ModelSpec{}.with({"pressure_stiffening", {{"amplitude", 0.8}, {"exponent", 2.0}}});
  const Dataset data = testing::synthetic_dataset(sim, truth, true);
  auto effects = testing::analytic_effects();
  const std::vector<EffectDescription> candidates{effects[1], effects[2]};
  for (const auto& o : {staged(), exhaustive()}) {
    const Diagnosis d = diagnose(sim, data, {}, candidates, testing::compass_search, o);
    REQUIRE(d.ok);
    INFO(to_string(o.strategy) << ": " << d.selection.verdict.statement);
    CHECK_FALSE(d.selection.verdict.resolved);
    CHECK(d.selection.verdict.kind != "resolved");
  }
}

TEST_CASE("a run plan lists every stage before the first run", "[unit][calibration]") {
  testing::AnalyticSimulator sim;
  const Dataset data = testing::synthetic_dataset(sim, {}, true);
  sim.calls = 0;
  const RunCostModel cost = [](const Experiment& e, const ModelSpec&) { return 0.01 * e.n_particles; };
  const DiagnosisPlan plan = plan_diagnosis(sim, data, {}, testing::analytic_effects(), staged(), cost, 2);
  const DiagnosisPlan old = plan_diagnosis(sim, data, {}, testing::analytic_effects(), exhaustive(), cost, 2);
  CHECK(sim.calls == 0);  // planning runs nothing
  INFO(plan_text(plan) << plan_text(old));
  // base 8 x 4, held-out 8 x 4, screening base 6 x 2, screening 4 candidates (5 parameters) x 2 values x 6 x 2
  REQUIRE(plan.stages.size() >= 5);
  CHECK(plan.stages[0].runs == 32);
  CHECK(plan.stages[1].runs == 32);
  CHECK(plan.stages[2].runs == 12);
  CHECK(plan.stages[3].runs == 5 * 2 * 12);
  // two refined candidates expected (the most expensive: one parameter each), R evaluations each
  const int R = staged().staged.refinements;
  CHECK(R == 3);
  CHECK(plan.stages[4].runs == 2 * R * 32);
  CHECK(plan.stages[4].runs_max == 4 * R * 32);  // all four, R evaluations each
  CHECK(plan.runs <= plan.runs_max);
  CHECK(old.runs > 2 * plan.runs);
  CHECK(plan.core_seconds > 0.0);
  const auto j = to_json(plan);
  for (const char* k : {"runs", "core_hours", "wall_hours", "stages"}) CHECK(j.contains(k));
  CHECK(plan_text(plan).find("screening") != std::string::npos);
  // One line per stage, however long its note: every stage name starts a line.
  const std::string text = plan_text(plan);
  for (const auto& s : plan.stages) CHECK(text.find("\n  " + s.name + " ") != std::string::npos);
}
