#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "granevo/calibration/selection.hpp"

using namespace granevo;
using namespace granevo::calibration;

namespace {

// A fit over `experiments` experiments of 6 bins each, chi2 split evenly.
FitSummary fit(double neg2ll, double chi2, int experiments = 8, double error = 0.1) {
  FitSummary f;
  f.neg2_log_likelihood = neg2ll;
  f.chi2 = chi2;
  f.n_bins = 6 * experiments;
  f.stress_rmse_rel = error;
  f.n_replicates = 6;
  f.noise = {0.5, 0.5, 0.0};
  for (int i = 0; i < experiments; ++i) f.experiments.push_back({std::string("e").append(std::to_string(i)), chi2 / experiments, 6, error});
  return f;
}

CandidateFit candidate(const std::string& name, int k, double neg2ll, double chi2, std::vector<std::string> signatures = {}) {
  CandidateFit c;
  c.effect = name;
  c.n_parameters = k;
  for (int i = 0; i < k; ++i) c.parameters[std::string("p").append(std::to_string(i))] = 0.1 * (i + 1);
  c.signatures = std::move(signatures);
  c.after = fit(neg2ll, chi2, 8, 0.05);
  return c;
}

DataCoverage rich_coverage() {
  DataCoverage c;
  c.n_experiments = 8;
  c.volumetric_all = true;
  c.n_pressures = 4;
  c.pressure_ratio = 4.25;
  c.min_final_strain = 0.04;
  c.min_small_strain_points = 6;
  c.n_strain_rates = 1;
  return c;
}


}  // namespace

TEST_CASE("information criteria charge for parameters as documented", "[unit][calibration]") {
  CHECK(information_criterion(100.0, 0, 48, Criterion::Bic) == 100.0);
  CHECK(information_criterion(100.0, 2, 48, Criterion::Bic) == Approx(100.0 + 2 * std::log(48.0)));
  CHECK(information_criterion(100.0, 2, 48, Criterion::Aicc) == Approx(100.0 + 4 + 12.0 / 45.0));
  CHECK(std::isinf(information_criterion(100.0, 3, 4, Criterion::Aicc)));
  CHECK_THROWS_AS(information_criterion(1.0, -1, 10, Criterion::Bic), InputError);
  CHECK(parse_criterion("AICc") == Criterion::Aicc);
  CHECK_THROWS_WITH(parse_criterion("DIC", "diagnose.criterion"), Catch::Contains("diagnose.criterion"));
}

TEST_CASE("a true one-parameter effect beats a two-parameter one with the same fit", "[unit][calibration]") {
  const FitSummary base = fit(400.0, 300.0);
  const Selection s = select_effect(
      base,
      {candidate("two_param", 2, 300.0, 50.0, {"small_strain_modulus", "volumetric_strain"}),
       candidate("one_param", 1, 300.0, 50.0, {"small_strain_modulus"})},
      [] {
        DataCoverage c = rich_coverage();
        c.volumetric_all = false;
        return c;
      }());
  REQUIRE(s.ranking.size() == 2);
  CHECK(s.ranking[0].effect == "one_param");
  CHECK(s.ranking[0].delta_criterion == Approx(100.0 - std::log(48.0)));
  CHECK(s.ranking[1].criterion - s.ranking[0].criterion == Approx(std::log(48.0)));
  // ln 48 = 3.9 < the margin 6: equally good fits are not told apart by a parameter charge
  // alone; they differ in volumetric strain, which was not measured.
  CHECK_FALSE(s.verdict.resolved);
  CHECK(s.verdict.kind == "ambiguous");
  REQUIRE(!s.verdict.recommendations.empty());
  CHECK(s.verdict.recommendations[0].measurement == "volumetric_strain");
  CHECK(s.verdict.recommendations[0].reason.find("two_param") != std::string::npos);
}

// diagnose_12's exhaustive run (12 experiments of 8 bins, k_t / k_n fitted at 0.0617 for a
// true 0.06) left tri_p030k at chi2 26.0 (p = 0.0011) on the held-out seeds and read "partially
// explains": one experiment of twelve below 0.01 happens to a complete model 11 % of the time.
TEST_CASE("whether a winner leaves an experiment beyond noise is judged over all experiments (Holm)", "[unit][calibration]") {
  auto summary = [](const std::vector<double>& chi2, double neg2ll, double error) {
    FitSummary f;
    f.neg2_log_likelihood = neg2ll;
    f.n_bins = 8 * static_cast<int>(chi2.size());
    f.stress_rmse_rel = error;
    f.n_replicates = 4;
    f.noise = {0.5, 0.5, 0.0};
    for (std::size_t i = 0; i < chi2.size(); ++i) {
      f.chi2 += chi2[i];
      f.experiments.push_back({std::string("e").append(std::to_string(i)), chi2[i], 8, error, {}, 0.0, 0.0});
    }
    return f;
  };
  DataCoverage cov = rich_coverage();
  cov.n_experiments = 12;
  const FitSummary base = summary(std::vector<double>(12, 30.0), 500.0, 0.2);
  auto judged = [&](const std::vector<double>& after) {
    CandidateFit c;
    c.effect = "soft_spring";
    c.n_parameters = 1;
    c.parameters["ratio"] = 0.06;
    c.signatures = {"small_strain_modulus"};
    c.after = summary(after, 300.0, 0.1);
    return select_effect(base, {c}, cov);
  };
  std::vector<double> after(12, 6.0);
  after[0] = 26.0;  // p = 0.00105 alone; Holm-adjusted over 12: 0.0126
  {
    const Selection s = judged(after);
    const auto& r = s.ranking[0];
    CHECK(r.experiments[0].p_after == Approx(0.00105).epsilon(0.02));
    CHECK(r.experiments[0].p_after_adjusted == Approx(12 * r.experiments[0].p_after));
    CHECK(r.leaves.empty());
    CHECK(s.verdict.kind == "resolved");
    CHECK(s.verdict.statement.find("every experiment is within noise after it (Holm-adjusted over 12)") != std::string::npos);
  }
  after[0] = 40.0;  // p = 2.6e-6: beyond noise however many experiments there are
  {
    const Selection s = judged(after);
    CHECK(s.ranking[0].leaves == std::vector<std::string>{"e0"});
    CHECK(s.verdict.kind == "partially_explains");
  }
  // A complete model (every experiment's chi2 drawn from chi2 with 8 degrees of freedom):
  // how often is some experiment "left beyond noise"? Raw p < 0.01 in one of 12: 1 - 0.99^12
  // = 11.4 %; Holm: at most 1 %.
  std::mt19937_64 rng(20261225);
  std::chi_squared_distribution<double> chi2_8(8.0);
  int flagged = 0, raw_flagged = 0;
  const int families = 2000;
  for (int k = 0; k < families; ++k) {
    for (auto& x : after) x = chi2_8(rng);
    const Selection s = judged(after);
    flagged += s.ranking[0].leaves.empty() ? 0 : 1;
    bool raw = false;
    for (const auto& x : s.ranking[0].experiments) raw = raw || x.p_after < 0.01;
    raw_flagged += raw ? 1 : 0;
  }
  const double rate = static_cast<double>(flagged) / families, raw_rate = static_cast<double>(raw_flagged) / families;
  INFO("family-wise rate " << rate << ", per-experiment rule " << raw_rate);
  CHECK(raw_rate > 0.08);
  CHECK(raw_rate < 0.15);
  CHECK(rate < 0.016);
}

TEST_CASE("a clear winner that leaves experiments beyond noise only partially explains", "[unit][calibration]") {
  const FitSummary base = fit(400.0, 300.0);
  CandidateFit good = candidate("rolling", 1, 320.0, 60.0, {"peak_stress"});
  // It fixes e0..e5 (chi2 37.5 -> 5 on 6 bins) and leaves e6, e7 beyond noise.
  for (int i = 0; i < 8; ++i) good.after.experiments[static_cast<std::size_t>(i)].chi2 = i < 6 ? 5.0 : 30.0;
  CandidateFit weak = candidate("hertz", 1, 380.0, 250.0, {"unload_reload_modulus"});
  CandidateFit broken = candidate("damping", 1, 0.0, 0.0);
  broken.ok = false;
  broken.message = "engine error";
  const Selection s = select_effect(base, {weak, broken, good}, rich_coverage());
  CHECK(s.ranking[0].effect == "rolling");
  CHECK(s.ranking[1].effect == "hertz");
  CHECK(s.ranking[2].effect == "damping");
  CHECK_FALSE(s.ranking[2].ok);
  // e6 and e7 stay beyond noise: "resolved" would claim more than the data say.
  CHECK_FALSE(s.verdict.resolved);
  CHECK(s.verdict.kind == "partially_explains");
  const auto& r = s.ranking[0];
  CHECK(r.fixes == std::vector<std::string>{"e0", "e1", "e2", "e3", "e4", "e5"});
  CHECK(r.leaves == std::vector<std::string>{"e6", "e7"});
  CHECK(r.experiments[6].change == ExperimentChange::Improved);
  CHECK(s.verdict.statement.find("No effect is resolved: rolling partially explains the misfit") == 0);
  CHECK(s.verdict.statement.find("the stress error goes from 10 % to 5 %") != std::string::npos);
  CHECK(s.verdict.statement.find("leaves beyond noise: e6, e7") != std::string::npos);
  CHECK(s.verdict.statement.find("edge of the parameter range") == std::string::npos);
  for (const auto& rec : s.verdict.recommendations) CHECK(rec.measurement != "more_seeds");

  // The same fit ending at the edge of its range (a hidden k_t / k_n = 0.06 fitted at the
  // range's 0.05 with 2 + 2 seeds, left partly explained; 3 + 3 fitted 0.055 and resolved it):
  // said, with more seeds as the first recommendation.
  CandidateFit edge = good;
  edge.at_range_edge = {"rolling.p0 = 0.1 (its lower bound)"};
  const Selection e = select_effect(base, {weak, broken, edge}, rich_coverage());
  CHECK(e.verdict.kind == "partially_explains");
  CHECK(e.verdict.statement.find("Its fit ends at the edge of the parameter range (rolling.p0 = 0.1 (its lower bound)): "
                                 "the data may want a value beyond it, or 6 seeds per experiment cannot pin it.") !=
        std::string::npos);
  REQUIRE_FALSE(e.verdict.recommendations.empty());
  CHECK(e.verdict.recommendations[0].measurement == "more_seeds");
  CHECK(e.verdict.recommendations[0].reason.find("now 6, e.g. 7") != std::string::npos);
  CHECK(to_json(e)["ranking"][0]["at_range_edge"][0] == "rolling.p0 = 0.1 (its lower bound)");
  const auto j = to_json(s);
  CHECK(j["ranking"][0]["effect"] == "rolling");
  CHECK(j["ranking"][0]["error_before"].get<double>() == Approx(0.1));
  CHECK(j["ranking"][0]["error_after"].get<double>() == Approx(0.05));
  CHECK(j["ranking"][0]["criterion"].get<double>() == Approx(320.0 + std::log(48.0)));
  CHECK(j["ranking"][2]["criterion"].is_null());
  CHECK(j["verdict"]["effect"].is_null());
}

TEST_CASE("a clear winner that brings every experiment within noise is resolved", "[unit][calibration]") {
  const FitSummary base = fit(400.0, 300.0);
  CandidateFit good = candidate("rolling", 1, 320.0, 40.0, {"peak_stress"});
  for (auto& e : good.after.experiments) e.chi2 = 5.0;
  const Selection s = select_effect(base, {candidate("hertz", 1, 380.0, 250.0), good}, rich_coverage());
  CHECK(s.verdict.resolved);
  CHECK(s.verdict.effect == "rolling");
  CHECK(s.verdict.kind == "resolved");
  CHECK(s.verdict.statement.find("rolling is resolved") == 0);
  CHECK(s.verdict.statement.find("every experiment is within noise after it") != std::string::npos);
  CHECK(s.dispersion == 1.0);  // the winner fits: no discrepancy scaling
}

TEST_CASE("a winner that raises the stress or modulus error is not resolved", "[unit][calibration]") {
  // Issue 13's case: a big misfit gain from volumetric strain alone while the stress error
  // (26.8 % -> 32.3 %) and the modulus error (25.9 % -> 30.0 %) grow.
  FitSummary base = fit(2400.0, 2000.0, 8, 0.268);
  base.modulus_rmse_rel = 0.259;
  base.chi2_by_observable = {{"stress", 600.0}, {"volumetric_strain", 1400.0}};
  CandidateFit rolling = candidate("rolling", 1, 1630.0, 1230.0, {"volumetric_strain"});
  rolling.after.stress_rmse_rel = 0.323;
  rolling.after.modulus_rmse_rel = 0.300;
  rolling.after.chi2_by_observable = {{"stress", 650.0}, {"volumetric_strain", 580.0}};
  for (std::size_t i = 0; i < rolling.after.experiments.size(); ++i) {
    rolling.after.experiments[i].chi2 = 1230.0 / 8;
    rolling.after.experiments[i].stress_rmse_rel = 0.323 + (i % 2 ? 0.01 : -0.01);  // a rise in every experiment
  }
  CandidateFit cohesion = candidate("cohesion", 1, 1900.0, 1500.0);
  cohesion.after.stress_rmse_rel = 0.28;
  const Selection s = select_effect(base, {rolling, cohesion}, rich_coverage());
  INFO(s.verdict.statement);
  CHECK_FALSE(s.verdict.resolved);
  CHECK(s.verdict.kind == "no_candidate_explains_misfit");
  // The model discrepancy: the best model's chi2 per degree of freedom divides every gain.
  CHECK(s.dispersion == Approx(1230.0 / 47.0));
  CHECK(s.ranking[0].delta_criterion == Approx(770.0 / (1230.0 / 47.0) - std::log(48.0)));
  CHECK(s.ranking[0].raises_stress_error);
  CHECK(s.ranking[0].raises_modulus_error);
  CHECK(s.ranking[0].gain_from == "volumetric_strain");
  CHECK(s.verdict.statement.find("raises the stress error and raises the small-strain modulus error") != std::string::npos);
  CHECK(s.verdict.statement.find("volumetric_strain") != std::string::npos);
}

TEST_CASE("improvements within the noise give 'none resolved' and no winner", "[unit][calibration]") {
  // Base consistent with the data (chi2 50 on 48 bins); gains of the size fitting one
  // parameter to noise gives.
  const FitSummary base = fit(400.0, 50.0);
  const Selection s = select_effect(
      base, {candidate("a", 1, 398.0, 48.0, {"peak_stress"}), candidate("b", 1, 397.0, 47.0), candidate("c", 2, 398.5, 48.5)},
      rich_coverage());
  CHECK_FALSE(s.verdict.resolved);
  CHECK(s.verdict.effect.empty());
  CHECK(s.verdict.kind == "model_fits_within_noise");
  CHECK(s.verdict.statement.find("No effect is resolved") == 0);
  CHECK(s.verdict.statement.find("already agrees with the measurements within the noise") != std::string::npos);
  CHECK(s.ranking[0].effect == "b");
  CHECK(s.ranking[0].delta_criterion < 0.0);
  CHECK(to_json(s)["verdict"]["effect"].is_null());

  // A candidate stopped at screening that could gain a little (bound 4 after its charge,
  // threshold 10): the verdict says how much less noise would decide it. Only the part of its
  // gain above what fitting one parameter to noise gives (1 + 2 sqrt 2 = 3.83 in -2 ln L)
  // scales with the noise, and a fit to noise still gains about 1 at any noise.
  FitSummary seedy = base;
  seedy.noise = {0.8, 0.2, 0.0};  // mostly the simulation's seeds
  CandidateFit weak = candidate("weak", 1, 0.0, 0.0);
  weak.screened_out = true;
  weak.optimistic_gain = 4.0 + std::log(48.0);
  const Selection w = select_effect(seedy, {candidate("a", 1, 398.0, 48.0), weak}, rich_coverage());
  INFO(w.verdict.statement);
  CHECK(w.verdict.kind == "model_fits_within_noise");
  bool says = false;
  for (const auto& r : w.verdict.recommendations)
    if (r.reason.find("to decide weak (at this design it could gain at most 4") == 0) {
      says = true;
      // Signal 4 + ln 48 - 3.83 = 4.04; (10 + ln 48 - 1) / 4.04 = 3.18 less variance, 0.314
      // of today's left, of which the measured sample is 0.2: 6 x 0.8 / 0.114 = about 43 seeds.
      // (Undiscounted it was (10 + ln 48) / (4 + ln 48) = 1.76 and 14 seeds: the rule that
      // asked for 19 seeds on hidden capillary bridges, which then did not decide them.)
      CHECK(r.measurement == "more_seeds");
      CHECK(r.reason.find("run about 43 seeds") != std::string::npos);
      CHECK(r.reason.find("factor 3.2 (counting only the part of the gain, 4.04 of 7.87 in -2 ln L, above what fitting 1 "
                          "parameter(s) to noise gives)") != std::string::npos);
    }
  CHECK(says);

  // Every candidate with a positive bound is named, largest bound first, each with its own
  // reduction: the largest bound need not be the hidden effect (capillary bridges bounded 2.3
  // behind cohesion's 6.93 on engine data). Bound 2: signal 2.04, (10 + ln 48 - 1) / 2.04 =
  // 6.3, more than the seeds' 80 % of the variance can give: packings about 6.3 times larger.
  // A candidate that cannot gain at all (bound <= 0) is not named.
  CandidateFit weaker = candidate("weaker", 1, 0.0, 0.0);
  weaker.screened_out = true;
  weaker.optimistic_gain = 2.0 + std::log(48.0);
  CandidateFit useless = candidate("useless", 1, 0.0, 0.0);
  useless.screened_out = true;
  useless.optimistic_gain = -1.0 + std::log(48.0);
  const Selection two = select_effect(seedy, {candidate("a", 1, 398.0, 48.0), weaker, useless, weak}, rich_coverage());
  INFO(two.verdict.statement);
  CHECK(two.verdict.kind == "model_fits_within_noise");
  std::vector<const Recommendation*> decide;
  for (const auto& r : two.verdict.recommendations) {
    if (r.reason.find("to decide ") == 0) decide.push_back(&r);
    CHECK(r.reason.find("useless") == std::string::npos);
  }
  REQUIRE(decide.size() == 2);
  CHECK(decide[0]->reason.find("to decide weak (") == 0);
  CHECK(decide[0]->measurement == "more_seeds");
  CHECK(decide[1]->reason.find("to decide weaker (at this design it could gain at most 2,") == 0);
  CHECK(decide[1]->measurement == "larger_packings");
  CHECK(decide[1]->reason.find("about 6.3 times larger") != std::string::npos);

  // A base that misses the data with no candidate helping: said so.
  const Selection missing = select_effect(fit(900.0, 550.0), {candidate("a", 1, 899.0, 549.0)}, rich_coverage());
  CHECK(missing.verdict.kind == "no_candidate_explains_misfit");
  CHECK(missing.verdict.statement.find("not among the candidates") != std::string::npos);
}

TEST_CASE("a hint below the threshold recommends the noise reduction that would resolve it", "[unit][calibration]") {
  // Gain 6 in -2 ln L: BIC gain 6 - ln 48 = 2.1 < 10. Of the 6, 1 + 2 sqrt 2 = 3.83 is what
  // fitting one parameter to noise gives; the signal 2.17 must reach 10 + ln 48 - 1 (a fit to
  // noise still gains about 1): the noise variance 5.9x smaller.
  const double needed = (10.0 + std::log(48.0) - 1.0) / (6.0 - 1.0 - 2.0 * std::sqrt(2.0));
  FitSummary base = fit(400.0, 50.0);
  base.noise = {0.95, 0.05, 0.0};  // mostly the simulation's seeds: more seeds suffice
  Selection s = select_effect(base, {candidate("a", 1, 394.0, 44.0)}, rich_coverage());
  CHECK(s.verdict.kind == "improvement_within_noise");
  REQUIRE(!s.verdict.recommendations.empty());
  CHECK(s.verdict.recommendations[0].measurement == "more_seeds");
  const int seeds = static_cast<int>(std::ceil(6 * 0.95 / (1.0 / needed - 0.05)));
  CHECK(seeds == 49);
  CHECK(s.verdict.recommendations[0].reason.find("about 49 seeds") != std::string::npos);

  // With 10 % of the variance the measured sample's, seeds would need 79 (13x today's), and
  // 5.9x larger packings cost less engine time: those are recommended, the seeds named.
  base.noise = {0.9, 0.1, 0.0};
  s = select_effect(base, {candidate("a", 1, 394.0, 44.0)}, rich_coverage());
  REQUIRE(!s.verdict.recommendations.empty());
  CHECK(s.verdict.recommendations[0].measurement == "larger_packings");
  CHECK(s.verdict.recommendations[0].reason.find("about 5.9 times larger") != std::string::npos);
  CHECK(s.verdict.recommendations[0].reason.find("more seeds alone would need about 79 (now 6)") != std::string::npos);

  base.noise = {0.5, 0.5, 0.0};  // half is the measured sample's own scatter: seeds cannot do it
  s = select_effect(base, {candidate("a", 1, 394.0, 44.0)}, rich_coverage());
  REQUIRE(!s.verdict.recommendations.empty());
  CHECK(s.verdict.recommendations[0].measurement == "larger_packings");
  CHECK(s.verdict.recommendations[0].reason.find("about 5.9 times larger") != std::string::npos);
}

TEST_CASE("per-experiment outcomes and coverage", "[unit][calibration]") {
  FitSummary before = fit(0, 0, 4), after = fit(0, 0, 4);
  before.experiments = {{"fixed", 30, 6, 0.2}, {"improved", 60, 6, 0.3}, {"worse", 3, 6, 0.1}, {"fine", 4, 6, 0.05}};
  after.experiments = {{"fixed", 5, 6, 0.1}, {"improved", 40, 6, 0.25}, {"worse", 12, 6, 0.2}, {"fine", 6, 6, 0.06}};
  const auto o = experiment_outcomes(before, after);
  REQUIRE(o.size() == 4);
  CHECK(o[0].change == ExperimentChange::Fixed);
  CHECK(o[1].change == ExperimentChange::Improved);
  CHECK(o[2].change == ExperimentChange::Worsened);
  CHECK(o[3].change == ExperimentChange::Fine);
  CHECK(o[0].p_before == Approx(chi_square_survival(30, 6)));

  Dataset d;
  for (double pc : {50e3, 100e3}) {
    Experiment x;
    x.confining_pressure_Pa = pc;
    x.strain_rate_per_s = 1.0;
    x.curve.axial_strain = {0, 0.001, 0.002, 0.01, 0.02};
    x.curve.axial_stress_Pa = {pc, pc, pc, pc, pc};
    d.experiments.push_back(x);
  }
  const DataCoverage c = coverage(d);
  CHECK(c.n_pressures == 2);
  CHECK(c.pressure_ratio == Approx(2.0));
  CHECK(c.min_final_strain == 0.02);
  CHECK(c.min_small_strain_points == 3);
  CHECK_FALSE(c.volumetric_all);
}

TEST_CASE("sample preparation comes before physics in the verdict", "[unit][calibration]") {
  // A winner that would be resolved on its misfit alone ...
  const auto with_packing = [](FitSummary f, double phi) {
    for (auto& e : f.experiments) e.packing = {4, phi, 0.004}, e.packing_sd = 0.004;
    return f;
  };
  const FitSummary base = with_packing(fit(400.0, 300.0), 0.600);
  CandidateFit good = candidate("rolling", 1, 320.0, 40.0, {"peak_stress"});
  for (auto& e : good.after.experiments) e.chi2 = 5.0;
  const CandidateFit other = candidate("hertz", 1, 380.0, 250.0);

  SECTION("the winner leaves the packing where it was: resolved, and phi is recommended when unmeasured") {
    good.after = with_packing(good.after, 0.601);
    const Selection s = select_effect(base, {other, good}, rich_coverage());
    CHECK(s.verdict.kind == "resolved");
    bool asks_phi = false;
    for (const auto& r : s.verdict.recommendations) asks_phi = asks_phi || r.measurement.find("initial packing fraction") != std::string::npos;
    CHECK(asks_phi);
    DataCoverage measured = rich_coverage();
    measured.n_packing_measured = 8;
    const Selection m = select_effect(base, {other, good}, measured);
    CHECK(m.verdict.kind == "resolved");
    for (const auto& r : m.verdict.recommendations) CHECK(r.measurement.find("initial packing fraction") == std::string::npos);
  }
  SECTION("the winner moves the packing and phi is not measured: not resolved, measure phi") {
    good.after = with_packing(good.after, 0.570);  // 0.03 = 10 standard errors
    const Selection s = select_effect(base, {other, good}, rich_coverage());
    CHECK_FALSE(s.verdict.resolved);
    CHECK(s.verdict.kind == "ambiguous");
    CHECK(s.verdict.statement.find("changes the initial packing fraction") != std::string::npos);
    REQUIRE(!s.verdict.recommendations.empty());
    CHECK(s.verdict.recommendations.front().measurement.find("initial packing fraction") != std::string::npos);
    CHECK(s.ranking.front().packing_shift == Approx(-0.03));
    // The same winner on a dataset that measures phi everywhere (and matches it): resolved.
    DataCoverage measured = rich_coverage();
    measured.n_packing_measured = 8;
    CHECK(select_effect(base, {other, good}, measured).verdict.kind == "resolved");
  }
  SECTION("the base model's packings do not start where the samples did: match the preparation first") {
    FitSummary wrong = base;
    wrong.preparation.n_measured = 8;
    wrong.preparation.n_differ = 8;
    wrong.preparation.differs = true;
    wrong.preparation.statement = "the sample preparation differs: measured phi 0.57, simulated 0.60";
    good.after = with_packing(good.after, 0.6);
    DataCoverage measured = rich_coverage();
    measured.n_packing_measured = 8;
    const Selection s = select_effect(wrong, {other, good}, measured);
    CHECK_FALSE(s.verdict.resolved);
    CHECK(s.verdict.kind == "preparation_differs");
    CHECK(s.verdict.statement.find("--match-packing") != std::string::npos);
  }
}

TEST_CASE("a verdict short of resolved says what is missing: phi, or a candidate left unfitted", "[unit][calibration]") {
  // The base model misses beyond noise, nothing explains it.
  const FitSummary base = fit(400.0, 300.0);
  CandidateFit weak = candidate("friction", 1, 396.0, 296.0);
  CandidateFit open;
  open.effect = "friction+contact_stiffness";
  open.effects = {"friction", "contact_stiffness"};
  open.n_parameters = 2;
  open.screened_out = true;
  open.optimistic_gain = 120.0;
  open.message = "not refined: the limit of 2 refined candidates was reached";
  const Selection s = select_effect(base, {weak, open}, rich_coverage());
  CHECK_FALSE(s.verdict.resolved);
  bool asks_phi = false;
  for (const auto& r : s.verdict.recommendations) asks_phi = asks_phi || r.measurement.find("initial packing fraction") != std::string::npos;
  CHECK(asks_phi);
  CHECK(s.verdict.statement.find("Not tested on the full design: friction+contact_stiffness") != std::string::npos);
  // With phi measured everywhere, phi is not asked for.
  DataCoverage measured = rich_coverage();
  measured.n_packing_measured = 8;
  for (const auto& r : select_effect(base, {weak}, measured).verdict.recommendations)
    CHECK(r.measurement.find("initial packing fraction") == std::string::npos);
}

TEST_CASE("a rise of the stress error that one noisy experiment makes is no rise", "[unit][calibration]") {
  // Measured on the hidden soft k_t case (held-out seeds, 4 experiments): 10.0 % -> 11.2 %
  // overall, per experiment -0.4, +9.2, -7.8, +0.7 points: three experiments fixed, one
  // held-out packing far off. The paired changes' mean (+0.4) is 0.1 of its standard error.
  FitSummary base = fit(400.0, 300.0, 4, 0.10);
  const double before[] = {0.068, 0.074, 0.124, 0.121}, after[] = {0.064, 0.166, 0.045, 0.128};
  for (int i = 0; i < 4; ++i) base.experiments[i].stress_rmse_rel = before[i];
  CandidateFit kt = candidate("kt", 1, 280.0, 160.0);
  kt.after = fit(280.0, 160.0, 4, 0.112);
  for (int i = 0; i < 4; ++i) kt.after.experiments[i].stress_rmse_rel = after[i];
  kt.after.stress_rmse_rel = 0.112;
  base.stress_rmse_rel = 0.100;
  const Selection noisy = select_effect(base, {kt}, rich_coverage());
  CHECK_FALSE(noisy.ranking[0].raises_stress_error);
  // The same overall rise made by every experiment is one.
  for (int i = 0; i < 4; ++i) kt.after.experiments[i].stress_rmse_rel = before[i] + 0.012 + 0.002 * i;
  const Selection real = select_effect(base, {kt}, rich_coverage());
  CHECK(real.ranking[0].raises_stress_error);
  // With fewer than 3 experiments the tolerance alone decides.
  SelectionOptions o;
  FitSummary two = base;
  two.experiments.resize(2);
  CandidateFit kt2 = kt;
  kt2.after.experiments.resize(2);
  kt2.after.experiments[0].stress_rmse_rel = 0.0;
  kt2.after.experiments[1].stress_rmse_rel = 0.5;
  CHECK(select_effect(two, {kt2}, rich_coverage(), o).ranking[0].raises_stress_error);
}

TEST_CASE("a lead over the runner-up that rests on one experiment is no lead", "[unit][calibration]") {
  // Two candidates fit within noise, the winner 9 ahead in total (margin 6), but all of it and
  // more from e0: on the other seven experiments the runner-up fits better. Ambiguous, naming
  // the experiment; the same lead spread over all eight experiments is resolved.
  FitSummary base = fit(400.0, 300.0);
  for (auto& e : base.experiments) e.neg2_log_likelihood = 50.0;
  auto spread = [](CandidateFit c, std::vector<double> misfits) {
    for (std::size_t i = 0; i < c.after.experiments.size(); ++i) {
      c.after.experiments[i].chi2 = 5.0;
      c.after.experiments[i].neg2_log_likelihood = misfits[i];
    }
    return c;
  };
  const CandidateFit runner = spread(candidate("contact", 1, 329.0, 40.0), {41, 41, 41, 41, 41, 41, 41, 42});
  {
    const CandidateFit best = spread(candidate("tangential", 1, 320.0, 40.0), {26, 42, 42, 42, 42, 42, 42, 42});
    const Selection s = select_effect(base, {best, runner}, rich_coverage());
    INFO(s.verdict.statement);
    CHECK_FALSE(s.verdict.resolved);
    CHECK(s.verdict.kind == "ambiguous");
    CHECK(s.verdict.statement.find("the lead over contact (9) rests on e0: without it contact fits better by 6") !=
          std::string::npos);
    // What it lacks is not less noise (the lead, 9, is already past the margin 6: no "factor
    // 0.67" reduction) but more experiments like e0.
    bool repeat = false;
    for (const auto& r : s.verdict.recommendations) {
      CHECK(r.measurement != "more_seeds");
      CHECK(r.measurement != "larger_packings");
      if (r.measurement == "repeat_experiment") {
        repeat = true;
        CHECK(r.reason == "repeat e0, or test more conditions near it: the lead over contact rests on it alone");
      }
    }
    CHECK(repeat);
  }
  {
    const CandidateFit best = spread(candidate("tangential", 1, 320.0, 40.0), {40, 40, 40, 40, 40, 40, 40, 40});
    const Selection s = select_effect(base, {best, runner}, rich_coverage());
    INFO(s.verdict.statement);
    CHECK(s.verdict.resolved);
    CHECK(s.verdict.effect == "tangential");
  }
}
