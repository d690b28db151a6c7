#include "granevo/calibration/selection.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <set>

#include "granevo/calibration/stats.hpp"
#include "granevo/error.hpp"
#include "text.hpp"

namespace granevo::calibration {

using nlohmann::json;

namespace {

// The per-experiment changes of the stress error (after - before, experiments matched by id):
// is their mean beyond z x its standard error? True (no evidence against a rise) with fewer
// than 3 matched experiments or no scatter.
bool stress_rise_beyond_scatter(const FitSummary& before, const FitSummary& after, double z) {
  std::vector<double> d;
  for (const auto& a : after.experiments)
    for (const auto& b : before.experiments)
      if (a.id == b.id) d.push_back(a.stress_rmse_rel - b.stress_rmse_rel);
  if (d.size() < 3) return true;
  const SampleStats change = sample_stats(d);
  return !(change.se() > 0.0) || change.mean > z * change.se();
}


constexpr double kInf = std::numeric_limits<double>::infinity();

using detail::fmt;
using detail::join;

json finite_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

// What each signature needs measured, and whether the dataset already has it.
struct SignatureNeed {
  std::string measurement;
  std::string words;
  bool measured;
};

SignatureNeed need_for(const std::string& signature, const DataCoverage& c, const SelectionOptions& o) {
  if (signature == "volumetric_strain")
    return {"volumetric_strain", "measure volumetric strain in every experiment", c.volumetric_all};
  if (signature == "unload_reload_modulus")
    return {"unload_reload_cycle", "add a small unload-reload cycle (it probes contact elasticity)", c.unload_reload};
  if (signature == "pressure_dependence")
    return {"wider_pressure_range",
            "test over a wider range of confining pressure (at least a factor " + fmt("%.3g", o.wide_pressure_ratio) + ")",
            c.n_pressures >= 2 && c.pressure_ratio >= o.wide_pressure_ratio};
  if (signature == "peak_stress" || signature == "large_strain_stress")
    return {"larger_strain", "compress to larger strain (past the peak, at least " + fmt("%.3g", 100 * o.large_strain) + " %)",
            c.min_final_strain >= o.large_strain};
  if (signature == "small_strain_modulus")
    return {"small_strain_sampling",
            "sample the curve densely below " + fmt("%.3g", 100 * o.small_strain_upper) + " % strain (at least " +
                std::to_string(o.small_strain_points) + " points)",
            c.min_small_strain_points >= o.small_strain_points};
  if (signature == "strain_rate_dependence")
    return {"second_strain_rate", "repeat some experiments at a second strain rate", c.n_strain_rates >= 2};
  return {signature, signature, true};
}

void add_unique(std::vector<Recommendation>& recs, Recommendation r) {
  for (const auto& x : recs)
    if (x.measurement == r.measurement) return;
  recs.push_back(std::move(r));
}

// What fitting k parameters to pure noise gains in -2 ln L, exceeded about 5 % of the time:
// chi2_k's mean k plus two of its standard deviations sqrt(2k) (k = 0 counts as 1 under the
// root). The verdict's "chance" level, and the part of a bound that less noise does not grow.
double noise_fit_gain(int k) { return k + 2.0 * std::sqrt(2.0 * std::max(k, 1)); }

// A ranked entry's name in verdicts: "a+b" for a pair.
std::string ranked_name(const RankedEffect& r) { return r.effects.size() > 1 ? join(r.effects, "+") : r.effect; }

// Recommends less noise: how far the noise variance must shrink for an improvement `gain`
// (in -2 ln L) of a fit with `k_fit` free parameters to reach `needed`, and whether seeds
// alone can do it. Part of a fitted gain is the fit to noise: k parameters fitted to pure
// noise gain chi2_k, mean k, and that part does not grow when the noise shrinks. Only the rest
// (the signal) scales with 1 / variance, so the signal is taken as the gain less
// k + 2 sqrt(2k) (about chi2_k's 95 % quantile: the same "chance" level the verdict uses) and
// the target is signal / target_fraction + k = needed. Without the discount the rule asked
// for 19 seeds to decide hidden capillary bridges (bound 2.3 at 2 seeds); 19 seeds raised the
// bound only to 3.55, and the discounted rule asks for larger samples instead, which is what
// the 19-seed diagnosis then concluded (docs/effects.md section 7). A gain no larger than the
// noise-fitting part carries no measurable signal: no reduction can be derived from it.
// k_fit = 0 (a difference between two fitted candidates, which fit the noise alike) takes the
// gain as all signal.
void noise_recommendations(std::vector<Recommendation>& recs, double gain, double needed, const FitSummary& base, int k_fit) {
  const double noise_fit = k_fit > 0 ? noise_fit_gain(k_fit) : 0.0;
  const double signal = gain - noise_fit;
  if (!(signal > 0.0) || !(needed > k_fit)) return;
  const double factor = (needed - k_fit) / signal;  // the variance must shrink by this factor
  if (!(factor > 1.0)) return;                       // it already would: the noise is not what blocks
  const double target = 1.0 / factor;                // remaining variance, as a fraction of today's
  const double s = base.noise.simulation_seeds, g = base.noise.measured_sample, m = base.noise.measurement;
  const int k = std::max(base.n_replicates, 1);
  const std::string counted =
      k_fit > 0 ? " (counting only the part of the gain, " + fmt("%.3g", signal) + " of " + fmt("%.3g", gain) +
                      " in -2 ln L, above what fitting " + std::to_string(k_fit) + " parameter(s) to noise gives)"
                : std::string();
  // More seeds cost only engine time and keep the lab's data; they are the recommendation
  // unless they would need more than 10x today's seeds where larger packings need less engine
  // time (a run's cost grows about linearly with its size): near the floor that the measured
  // sample sets, the seed count diverges (483 seeds were once asked for).
  const double size = target > m && s + g > 0.0 ? (s + g) / (target - m) : kInf;
  const int seeds = target > g + m && s > 0.0 ? static_cast<int>(std::ceil(k * s / (target - g - m))) : 0;
  const bool seeds_affordable = seeds > 0 && (seeds <= 10 * k || static_cast<double>(seeds) / k <= size);
  if (seeds_affordable) {
    add_unique(recs, {"more_seeds", "run about " + std::to_string(std::max(seeds, k + 1)) + " seeds per experiment (now " +
                                        std::to_string(k) + "): the noise variance must fall by a factor " +
                                        fmt("%.2g", factor) + counted + " and " + fmt("%.0f", 100 * s) +
                                        " % of it is the simulation's seed scatter"});
    return;
  }
  if (std::isfinite(size)) {
    const std::string why_not_seeds =
        (seeds > 0 ? "more seeds alone would need about " + std::to_string(seeds) + " (now " + std::to_string(k) + "), since "
                   : std::string("more seeds alone cannot do it since ")) +
        fmt("%.0f", 100 * (g + m)) + " % of it is the measured sample's own scatter and measurement noise";
    add_unique(recs, {"larger_packings",
                      "use packings about " + fmt("%.2g", size) +
                          " times larger (simulated, and measured samples or repeated tests): the noise variance must "
                          "fall by a factor " +
                          fmt("%.2g", factor) + counted + ", " + why_not_seeds +
                          " (the factor assumes scatter variance ~ 1/size; it falls more slowly in practice)"});
    return;
  }
  add_unique(recs, {"more_precise_measurements",
                    "measure more precisely or repeat each experiment: the noise variance must fall by a factor " +
                        fmt("%.2g", factor) + counted + " and measurement noise alone is " + fmt("%.0f", 100 * m) + " % of it"});
}

}  // namespace

std::string criterion_name(Criterion c) { return c == Criterion::Bic ? "BIC" : "AICc"; }

Criterion parse_criterion(const std::string& name, const std::string& where) {
  if (name == "BIC" || name == "bic") return Criterion::Bic;
  if (name == "AICc" || name == "aicc") return Criterion::Aicc;
  throw InputError(where, "must be \"BIC\" or \"AICc\"", "\"" + name + "\"");
}

double information_criterion(double neg2ll, int k, int n, Criterion c) {
  if (k < 0) throw InputError("information_criterion.k", "must be >= 0", std::to_string(k));
  if (n < 1) throw InputError("information_criterion.n", "must be >= 1", std::to_string(n));
  if (c == Criterion::Bic) return neg2ll + k * std::log(static_cast<double>(n));
  if (n - k - 1 <= 0) return kInf;
  return neg2ll + 2.0 * k + 2.0 * k * (k + 1.0) / (n - k - 1.0);
}

void SelectionOptions::validate() const {
  auto positive = [](double v, const char* key) {
    if (!(v > 0.0 && std::isfinite(v))) throw InputError(std::string("selection.") + key, "must be finite and > 0", to_message(v));
  };
  positive(resolve_threshold, "resolve_threshold");
  positive(runner_up_margin, "runner_up_margin");
  positive(experiment_delta_chi2, "experiment_delta_chi2");
  positive(wide_pressure_ratio, "wide_pressure_ratio");
  positive(large_strain, "large_strain");
  positive(small_strain_upper, "small_strain_upper");
  if (!(fit_alpha > 0.0 && fit_alpha < 1.0)) throw InputError("selection.fit_alpha", "must be in (0, 1)", to_message(fit_alpha));
  if (small_strain_points < 1) throw InputError("selection.small_strain_points", "must be >= 1", std::to_string(small_strain_points));
}

FitSummary summarize(const DatasetComparison& c) {
  FitSummary f;
  f.neg2_log_likelihood = c.misfit.neg2_log_likelihood;
  f.chi2 = c.misfit.chi2;
  f.n_bins = c.misfit.n_bins;
  f.stress_rmse_rel = c.stress_rmse_rel;
  f.noise = c.misfit.noise;
  f.n_replicates = c.experiments.empty() ? 0 : std::numeric_limits<int>::max();
  double vol = 0.0, mod = 0.0, mod_noise = 0.0;
  int n_vol = 0, n_mod = 0, n_mod_noise = 0;
  for (const auto& e : c.experiments) {
    f.experiments.push_back({e.id, e.misfit.chi2, e.misfit.n_bins, e.stress_rmse_rel, e.packing.simulated,
                             e.packing.pooled_sd.value_or(e.packing.simulated.sd), e.misfit.neg2_log_likelihood});
    f.n_replicates = std::min(f.n_replicates, e.n_replicates);
    if (e.volumetric_rmse) vol += *e.volumetric_rmse * *e.volumetric_rmse, ++n_vol;
    if (e.modulus.rel_error && std::isfinite(*e.modulus.rel_error)) mod += *e.modulus.rel_error * *e.modulus.rel_error, ++n_mod;
    if (e.modulus.noise_sd && std::isfinite(*e.modulus.noise_sd)) mod_noise += *e.modulus.noise_sd * *e.modulus.noise_sd, ++n_mod_noise;
    for (const auto& b : e.misfit.bins) f.chi2_by_observable[b.observable] += b.z * b.z;
  }
  if (n_vol > 0) f.volumetric_rmse = std::sqrt(vol / n_vol);
  if (n_mod > 0) f.modulus_rmse_rel = std::sqrt(mod / n_mod);
  if (n_mod_noise > 0) f.modulus_noise_rel = std::sqrt(mod_noise / n_mod_noise);
  f.preparation = c.preparation;
  return f;
}

DataCoverage coverage(const Dataset& dataset, const SelectionOptions& options) {
  DataCoverage c;
  c.n_experiments = static_cast<int>(dataset.experiments.size());
  if (dataset.experiments.empty()) return c;
  c.volumetric_all = true;
  std::set<double> pressures, rates;
  c.min_final_strain = kInf;
  c.min_small_strain_points = std::numeric_limits<int>::max();
  for (const auto& e : dataset.experiments) {
    c.volumetric_all = c.volumetric_all && e.curve.has_volumetric_strain();
    pressures.insert(e.confining_pressure_Pa);
    rates.insert(e.strain_rate_per_s);
    c.min_final_strain = std::min(c.min_final_strain, e.curve.axial_strain.empty() ? 0.0 : e.curve.axial_strain.back());
    const auto n = std::count_if(e.curve.axial_strain.begin(), e.curve.axial_strain.end(),
                                 [&](double s) { return s <= options.small_strain_upper; });
    c.min_small_strain_points = std::min(c.min_small_strain_points, static_cast<int>(n));
    c.unload_reload = c.unload_reload || !e.curve.cycles.empty();
    if (e.initial_density) ++c.n_packing_measured;
  }
  c.n_pressures = static_cast<int>(pressures.size());
  c.pressure_ratio = *pressures.rbegin() / *pressures.begin();
  c.n_strain_rates = static_cast<int>(rates.size());
  return c;
}

std::vector<std::string> remaining_failures(const FailureReport& report, const SelectionOptions& o) {
  std::vector<std::string> out;
  for (const auto& t : report.trends) {
    if (!t.significant) continue;
    const double size = t.feature == "mean" ? std::fabs(t.fit.intercept)
                                            : std::max(std::fabs(t.fit.predict(t.fit.x_min)), std::fabs(t.fit.predict(t.fit.x_max)));
    const double material = t.quantity == "volumetric_bias" ? o.material_misfit_volumetric : o.material_misfit_rel;
    if (size >= material) out.push_back(t.statement);
  }
  return out;
}

std::string change_name(ExperimentChange c) {
  switch (c) {
    case ExperimentChange::Fixed: return "fixed";
    case ExperimentChange::Improved: return "improved";
    case ExperimentChange::Unchanged: return "unchanged";
    case ExperimentChange::Worsened: return "worsened";
    case ExperimentChange::Fine: return "fine";
  }
  return "unchanged";
}

std::vector<ExperimentOutcome> experiment_outcomes(const FitSummary& before, const FitSummary& after,
                                                   const SelectionOptions& o) {
  std::vector<ExperimentOutcome> out;
  for (const auto& b : before.experiments) {
    const auto it = std::find_if(after.experiments.begin(), after.experiments.end(), [&](const auto& a) { return a.id == b.id; });
    if (it == after.experiments.end()) continue;
    ExperimentOutcome x;
    x.id = b.id;
    x.chi2_before = b.chi2;
    x.chi2_after = it->chi2;
    x.n_bins = b.n_bins;
    x.p_before = b.n_bins > 0 ? chi_square_survival(b.chi2, b.n_bins) : 1.0;
    x.p_after = it->n_bins > 0 ? chi_square_survival(it->chi2, it->n_bins) : 1.0;
    x.error_before = b.stress_rmse_rel;
    x.error_after = it->stress_rmse_rel;
    x.misfit_before = b.neg2_log_likelihood;
    x.misfit_after = it->neg2_log_likelihood;
    const bool bad_before = x.p_before < o.fit_alpha, bad_after = x.p_after < o.fit_alpha;
    const double delta = x.chi2_before - x.chi2_after;
    if (bad_before && !bad_after) x.change = ExperimentChange::Fixed;
    else if (delta >= o.experiment_delta_chi2) x.change = ExperimentChange::Improved;
    else if (-delta >= o.experiment_delta_chi2) x.change = ExperimentChange::Worsened;
    else if (!bad_before && !bad_after) x.change = ExperimentChange::Fine;
    else x.change = ExperimentChange::Unchanged;
    out.push_back(x);
  }
  return out;
}

namespace {

Selection select_effect_rules(const FitSummary& baseline, const std::vector<CandidateFit>& candidates,
                              const DataCoverage& cov, const SelectionOptions& o) {
  o.validate();
  if (baseline.n_bins < 1) throw InputError("select_effect.baseline", "needs a misfit over at least one bin", "0 bins");
  Selection s;
  s.criterion = o.criterion;
  s.baseline = baseline;
  const int n = baseline.n_bins;
  s.baseline_criterion = information_criterion(baseline.neg2_log_likelihood, 0, n, o.criterion);
  s.baseline_p_value = chi_square_survival(baseline.chi2, n);
  const int beyond_before = static_cast<int>(std::count_if(baseline.experiments.begin(), baseline.experiments.end(), [&](const auto& e) {
    return e.n_bins > 0 && chi_square_survival(e.chi2, e.n_bins) < o.fit_alpha;
  }));

  // Model discrepancy: the chi2 per degree of freedom of the best-fitting model considered
  // (the base model or a candidate), at least 1.
  // Only when even that model misses the data beyond the noise (chi2 p < fit_alpha): a model
  // that fits is judged with the seed noise alone.
  if (o.model_discrepancy) {
    double ratio = baseline.chi2 / n, chi2 = baseline.chi2;
    int dof = n;
    for (const auto& c : candidates)
      if (c.ok && !c.screened_out && c.after.n_bins == n && c.after.chi2 / std::max(1, n - c.n_parameters) < ratio) {
        ratio = c.after.chi2 / std::max(1, n - c.n_parameters);
        chi2 = c.after.chi2;
        dof = std::max(1, n - c.n_parameters);
      }
    if (std::isfinite(ratio) && chi_square_survival(chi2, dof) < o.fit_alpha) s.dispersion = std::max(1.0, ratio);
  }
  const double dispersion = s.dispersion;

  for (const auto& c : candidates) {
    RankedEffect r;
    r.effect = c.effect;
    r.effects = c.effects.empty() ? std::vector<std::string>{c.effect} : c.effects;
    r.parameters = c.parameters;
    r.n_parameters = c.n_parameters;
    r.ok = c.ok && !c.screened_out;
    r.message = c.message;
    r.error_before = baseline.stress_rmse_rel;
    r.volumetric_error_before = baseline.volumetric_rmse;
    r.modulus_error_before = baseline.modulus_rmse_rel;
    r.misfit_before = baseline.neg2_log_likelihood;
    const double charge = information_criterion(0.0, c.n_parameters, n, o.criterion);
    if (c.screened_out) {
      r.status = "screened_out";
      r.optimistic_delta = c.optimistic_gain - charge;
    } else if (!c.ok) {
      r.status = "failed";
    }
    if (r.ok && c.after.n_bins != n) {
      r.ok = false;
      r.status = "failed";
      r.message = "compared on " + std::to_string(c.after.n_bins) + " misfit bins, the base model on " +
                  std::to_string(n) + ": the simulated strain range differs";
    }
    if (r.ok) {
      r.error_after = c.after.stress_rmse_rel;
      r.volumetric_error_after = c.after.volumetric_rmse;
      r.modulus_error_after = c.after.modulus_rmse_rel;
      r.misfit_after = c.after.neg2_log_likelihood;
      const double gain = baseline.neg2_log_likelihood - c.after.neg2_log_likelihood;
      r.delta_criterion_unscaled = gain - charge;
      r.delta_criterion = gain / dispersion - charge;
      r.criterion = s.baseline_criterion - r.delta_criterion;
      r.experiments = experiment_outcomes(baseline, c.after, o);
      // "Every experiment within noise after it" is one claim about all E experiments: judged
      // per experiment at fit_alpha it fails for a complete model with probability
      // 1 - (1 - fit_alpha)^E (11 % at 12 experiments). Holm's step-down adjustment keeps that
      // family-wise rate at fit_alpha; the per-experiment fixed / worsened labels stay raw.
      std::vector<double> p_after;
      for (const auto& x : r.experiments) p_after.push_back(x.p_after);
      const std::vector<double> adjusted = holm_adjust(p_after);
      for (std::size_t i = 0; i < r.experiments.size(); ++i) {
        auto& x = r.experiments[i];
        x.p_after_adjusted = adjusted[i];
        if (x.change == ExperimentChange::Fixed) r.fixes.push_back(x.id);
        if (x.change == ExperimentChange::Worsened) r.worsens.push_back(x.id);
        if (x.p_after_adjusted < o.fit_alpha) r.leaves.push_back(x.id);
      }
      r.remaining_failures = c.remaining_failures;
      r.at_range_edge = c.at_range_edge;
      for (const auto& b : baseline.experiments)
        for (const auto& a : c.after.experiments) {
          if (a.id != b.id || a.packing.n == 0 || b.packing.n == 0) continue;
          const double shift = a.packing.mean - b.packing.mean;
          const double se = std::sqrt(a.packing_sd * a.packing_sd / a.packing.n + b.packing_sd * b.packing_sd / b.packing.n);
          const double z = se > 0.0 ? shift / se : (shift != 0.0 ? kInf : 0.0);
          if (std::fabs(z) > std::fabs(r.packing_shift_z)) r.packing_shift_z = z, r.packing_shift = shift, r.packing_shift_experiment = a.id;
        }
      r.lowers_stress_error = c.after.stress_rmse_rel < baseline.stress_rmse_rel;
      r.raises_stress_error =
          c.after.stress_rmse_rel > baseline.stress_rmse_rel * (1.0 + o.stress_tolerance_rel) + o.stress_tolerance_abs &&
          stress_rise_beyond_scatter(baseline, c.after, o.stress_raise_z);
      r.raises_modulus_error = baseline.modulus_rmse_rel && c.after.modulus_rmse_rel &&
                               *c.after.modulus_rmse_rel > *baseline.modulus_rmse_rel * (1.0 + o.modulus_tolerance_rel) +
                                                               o.modulus_tolerance_abs;
      // Where the fall of the misfit came from (diagonal approximation).
      double total = 0.0, largest = -kInf;
      for (const auto& [obs, before] : baseline.chi2_by_observable) {
        const auto it = c.after.chi2_by_observable.find(obs);
        const double fall = before - (it == c.after.chi2_by_observable.end() ? before : it->second);
        if (fall > 0.0) total += fall;
        if (fall > largest) largest = fall, r.gain_from = obs;
      }
      r.gain_share = total > 0.0 && largest > 0.0 ? largest / total : 0.0;
    } else {
      r.criterion = kInf;
      r.delta_criterion = -kInf;
      r.delta_criterion_unscaled = -kInf;
      r.misfit_after = kInf;
      r.error_after = kInf;
    }
    s.ranking.push_back(std::move(r));
  }
  // Fitted candidates by criterion, then the screened-out ones by their bound, failed last.
  auto order = [](const RankedEffect& r) { return r.ok ? 0 : r.status == "screened_out" ? 1 : 2; };
  std::stable_sort(s.ranking.begin(), s.ranking.end(), [&](const auto& a, const auto& b) {
    if (order(a) != order(b)) return order(a) < order(b);
    if (a.ok) return a.criterion < b.criterion;
    if (a.optimistic_delta && b.optimistic_delta) return *a.optimistic_delta > *b.optimistic_delta;
    return false;
  });

  Verdict& v = s.verdict;
  std::vector<const RankedEffect*> ok;
  for (const auto& r : s.ranking)
    if (r.ok) ok.push_back(&r);
  const bool base_fits = s.baseline_p_value >= o.fit_alpha;
  const std::string base_words = "the base model's misfit is chi2 = " + fmt("%.4g", baseline.chi2) + " over " +
                                 std::to_string(n) + " bins (p = " + fmt("%.2g", s.baseline_p_value) + ")";
  const std::string discrepancy_words =
      dispersion > 1.0 ? " (misfit differences divided by " + fmt("%.3g", dispersion) +
                             ", the best candidate's chi2 per degree of freedom: no candidate fits within the noise)"
                       : std::string();

  auto signatures_of = [&](const RankedEffect& e) {
    std::set<std::string> sigs;
    for (const auto& c : candidates)
      if (c.effect == e.effect) sigs.insert(c.signatures.begin(), c.signatures.end());
    return sigs;
  };
  auto coverage_recommendations = [&](const std::vector<const RankedEffect*>& effects, bool only_differing) {
    std::map<std::string, int> count;
    for (const auto* e : effects)
      for (const auto& sig : signatures_of(*e)) ++count[sig];
    for (const auto& [sig, k] : count) {
      if (only_differing && k == static_cast<int>(effects.size())) continue;
      const SignatureNeed need = need_for(sig, cov, o);
      if (need.measured) continue;
      std::vector<std::string> who;
      for (const auto* e : effects)
        if (signatures_of(*e).count(sig)) who.push_back(e->effect);
      add_unique(v.recommendations, {need.measurement, need.words + ": " + sig + " is a signature of " + join(who) +
                                                           " and is not measured"});
    }
  };

  if (ok.empty()) {
    std::vector<const RankedEffect*> screened;
    for (const auto& r : s.ranking)
      if (r.status == "screened_out") screened.push_back(&r);
    v.kind = base_fits ? "model_fits_within_noise" : "no_candidate_explains_misfit";
    if (screened.empty()) {
      v.statement = "No effect is resolved: no candidate could be calibrated; " + base_words + ".";
    } else {
      v.statement = "No effect is resolved: every candidate was stopped at screening, none could gain the " +
                    criterion_name(o.criterion) + " threshold " + fmt("%.3g", o.resolve_threshold) + " (best bound: " +
                    screened.front()->effect + ", at most " + fmt("%.3g", screened.front()->optimistic_delta.value_or(0.0)) +
                    "); " + base_words + ".";
      coverage_recommendations(screened, false);
    }
    return s;
  }
  // A pair may win only when it beats each of its own effects alone by the resolve threshold
  // (forward selection: the second effect must earn its place).
  auto single_delta = [&](const std::string& effect) {
    for (const auto* r : ok)
      if (r->effects.size() == 1 && r->effect == effect) return r->delta_criterion;
    return -kInf;
  };
  auto eligible = [&](const RankedEffect& r) {
    if (r.effects.size() < 2) return true;
    for (const auto& e : r.effects)
      if (r.delta_criterion - single_delta(e) < o.resolve_threshold) return false;
    return true;
  };
  const RankedEffect* best_ptr = nullptr;
  for (const auto* r : ok)
    if (eligible(*r)) {
      best_ptr = r;
      break;
    }
  if (!best_ptr) best_ptr = ok.front();
  const RankedEffect& best = *best_ptr;
  auto rival = [&](const RankedEffect& r) {
    if (&r == &best || !eligible(r)) return false;
    // A pair that contains the best effect is that effect plus something: not a rival.
    return !(r.effects.size() > 1 && std::count(r.effects.begin(), r.effects.end(), best.effect));
  };
  const RankedEffect* runner = nullptr;
  for (const auto* r : ok)
    if (rival(*r)) {
      runner = r;
      break;
    }
  // The screened-out candidates could at most reach their bound.
  const RankedEffect* bounded = nullptr;
  for (const auto& r : s.ranking)
    if (r.status == "screened_out" && r.optimistic_delta && rival(r) &&
        (!bounded || *r.optimistic_delta > *bounded->optimistic_delta))
      bounded = &r;
  double gap = runner ? best.delta_criterion - runner->delta_criterion : kInf;
  const bool bound_blocks = bounded && best.delta_criterion - *bounded->optimistic_delta < o.runner_up_margin;
  if (bounded) gap = std::min(gap, best.delta_criterion - *bounded->optimistic_delta);
  const double gain = baseline.neg2_log_likelihood - best.misfit_after;  // before the parameter charge
  const double charge = information_criterion(0.0, best.n_parameters, n, o.criterion);
  const double chance = noise_fit_gain(best.n_parameters);
  const bool strong = best.delta_criterion >= o.resolve_threshold;
  // The lead over a fitted rival must not rest on one experiment: without any single one the
  // winner must still fit better (leave-one-experiment-out). Near-degenerate candidates (three
  // effects that all stiffen the unloading, say) otherwise win by the margin on one
  // experiment's noise while the others prefer the rival (issue 13: tangential springs
  // "resolved" over the true elastic-plastic contacts, 8.9 ahead of contact_stiffness, all of
  // it from one of three experiments).
  struct Fragile {
    const RankedEffect* rival;
    std::string experiment;
    double lead_without;
  };
  std::vector<Fragile> fragile;
  for (const auto* r : ok) {
    if (!rival(*r) || best.experiments.size() < 2) continue;
    const double lead = best.delta_criterion - r->delta_criterion;
    Fragile worst{r, "", kInf};
    for (const auto& bx : best.experiments)
      for (const auto& rx : r->experiments) {
        if (rx.id != bx.id) continue;
        const double without = lead - (rx.misfit_after - bx.misfit_after) / dispersion;
        if (without < worst.lead_without) worst.experiment = bx.id, worst.lead_without = without;
      }
    if (!worst.experiment.empty() && worst.lead_without < 0.0) fragile.push_back(worst);
  }
  const bool clear = gap >= o.runner_up_margin && fragile.empty();
  const bool honest = !best.raises_stress_error && !best.raises_modulus_error;
  const bool fixes_some = !best.fixes.empty() || beyond_before == 0;
  const std::string name = best.effects.size() > 1 ? "the pair " + join(best.effects, " + ") : best.effect;

  auto errors_words = [&]() {
    return "the stress error goes from " + fmt("%.3g", 100 * best.error_before) + " % to " +
           fmt("%.3g", 100 * best.error_after) + " %" +
           (best.volumetric_error_before && best.volumetric_error_after
                ? ", the volumetric-strain RMSE from " + fmt("%.3g", 100 * *best.volumetric_error_before) + " % to " +
                      fmt("%.3g", 100 * *best.volumetric_error_after) + " % strain"
                : std::string()) +
           (best.modulus_error_before && best.modulus_error_after
                ? ", the small-strain modulus error from " + fmt("%.3g", 100 * *best.modulus_error_before) + " % to " +
                      fmt("%.3g", 100 * *best.modulus_error_after) + " %"
                : std::string());
  };
  // A fit that ends at the edge of its parameter range: the data may want a value beyond it,
  // or the calibration seeds are too few to pin it (then the held-out seeds judge a value the
  // data do not support, and experiments stay beyond noise that the true value fits).
  const bool at_edge = !best.at_range_edge.empty();
  const std::string edge_values = join(best.at_range_edge, "; ");
  const int seeds_now = std::max(baseline.n_replicates, 1);
  const std::string edge_words = at_edge ? " Its fit ends at the edge of the parameter range (" + edge_values +
                                               "): the data may want a value beyond it, or " +
                                               std::to_string(seeds_now) + " seeds per experiment cannot pin it."
                                         : std::string();
  auto gain_words = [&]() {
    return best.gain_from.empty() ? std::string()
                                  : " " + fmt("%.0f", 100 * best.gain_share) + " % of the fall of the misfit is in " +
                                        best.gain_from + ".";
  };

  // Sample preparation before physics. (a) Where the dataset measures the initial packing
  // fraction and the base model's packings do not start there, every candidate is judged
  // against a wrongly prepared sample: nothing is resolved until the preparation is matched.
  const bool phi_unmeasured = cov.n_packing_measured < cov.n_experiments;
  if (baseline.preparation.differs && strong) {
    v.kind = "preparation_differs";
    v.statement = "No effect is resolved: " + baseline.preparation.statement +
                  ". The candidates were judged on packings that do not start where the samples did, so their gains "
                  "(best: " + name + ", " + criterion_name(o.criterion) + " gain " + fmt("%.3g", best.delta_criterion) +
                  ") may stand for the preparation. Match the preparation first (compare/diagnose --match-packing, or "
                  "model.preparation.target_packing_fraction = \"measured\"), then diagnose again.";
    add_unique(v.recommendations, {"a model prepared to the measured initial packing fraction",
                                   "the simulated packings differ from the measured ones beyond noise (--match-packing)"});
    return s;
  }
  // (b) Where it does not measure phi, a winner that also moves the packing cannot be told
  // from another sample preparation.
  const bool moves_packing = std::fabs(best.packing_shift_z) >= o.packing_shift_z;
  if (phi_unmeasured && moves_packing && strong && clear && honest) {
    v.kind = "ambiguous";
    v.statement = "No effect is resolved: " + name + " improves the " + criterion_name(o.criterion) + " by " +
                  fmt("%.3g", best.delta_criterion) + discrepancy_words + ", but it also changes the initial packing " +
                  "fraction (by " + fmt("%+.3g", best.packing_shift) + " in " + best.packing_shift_experiment + ", " +
                  fmt("%.1f", std::fabs(best.packing_shift_z)) + " standard errors), which " +
                  (cov.n_packing_measured == 0 ? std::string("the dataset does not measure")
                                               : "the dataset measures for only " + std::to_string(cov.n_packing_measured) +
                                                     " of " + std::to_string(cov.n_experiments) + " experiments") +
                  ": another sample preparation would explain the misfit as well; " + errors_words() + ".";
    add_unique(v.recommendations, {"initial packing fraction (density at the start of shear) of every sample",
                                   name + " moves the simulated initial packing fraction; without the measured one a "
                                          "preparation difference cannot be ruled out"});
    return s;
  }

  if (strong && clear && honest && fixes_some && best.leaves.empty() && best.remaining_failures.empty()) {
    v.resolved = true;
    v.effect = ranked_name(best);
    v.kind = "resolved";
    v.statement = name + " " + (best.effects.size() > 1 ? "is" : "is") + " resolved: it improves the " +
                  criterion_name(o.criterion) + " by " + fmt("%.3g", best.delta_criterion) + " (threshold " +
                  fmt("%.3g", o.resolve_threshold) + ")" + discrepancy_words +
                  (runner ? " and beats the runner-up " + runner->effect + " by " +
                                fmt("%.3g", best.delta_criterion - runner->delta_criterion) + " (margin " +
                                fmt("%.3g", o.runner_up_margin) + ")"
                          : std::string()) +
                  "; " + errors_words() + ". It fixes " +
                  (best.fixes.empty() ? std::string("no experiment outright (none was beyond noise)") : join(best.fixes)) +
                  "; every experiment is within noise after it (Holm-adjusted over " + std::to_string(best.experiments.size()) +
                  ")." + edge_words;
    if (phi_unmeasured)
      add_unique(v.recommendations, {"initial packing fraction (density at the start of shear) of every sample",
                                     "it would show whether the samples were prepared as the model assumes (the "
                                     "packing_friction candidate stands for preparation; docs/calibration.md, section 5a)"});
    return s;
  }

  if (strong && clear && honest) {
    v.kind = "partially_explains";
    v.statement = "No effect is resolved: " + name + " partially explains the misfit (" + criterion_name(o.criterion) +
                  " gain " + fmt("%.3g", best.delta_criterion) + discrepancy_words + "; " + errors_words() + ")" +
                  (best.fixes.empty() ? std::string(", but fixes no experiment") : ", fixes " + join(best.fixes)) +
                  (best.leaves.empty() ? std::string() : " and leaves beyond noise: " + join(best.leaves)) + "." +
                  (best.remaining_failures.empty() ? std::string()
                                                   : " A systematic misfit remains: " + join(best.remaining_failures, "; ") + ".") +
                  gain_words() + " Something else is missing too: " +
                  (best.effects.size() > 1 ? "a third effect, " : "a second effect, ") +
                  "the sample preparation, or a physical effect not among the candidates." + edge_words;
    if (at_edge)
      add_unique(v.recommendations,
                 {"more_seeds", "refit with more seeds per experiment (now " + std::to_string(seeds_now) + ", e.g. " +
                                    std::to_string(seeds_now + 1) + "): " + name + "'s fit ends at the edge of its range (" +
                                    edge_values +
                                    "), where a few noisy seeds can hold it; if it stays there, the range is too narrow "
                                    "for these data (widen it in a copy of the effect, docs/effects.md)"});
    coverage_recommendations({&best}, false);
    return s;
  }

  if (strong && clear && !honest) {
    v.kind = "no_candidate_explains_misfit";
    v.statement = "No effect is resolved: " + name + " lowers the misfit (" + criterion_name(o.criterion) + " gain " +
                  fmt("%.3g", best.delta_criterion) + discrepancy_words + ") but " +
                  (best.raises_stress_error ? "raises the stress error" : std::string("")) +
                  (best.raises_stress_error && best.raises_modulus_error ? " and " : "") +
                  (best.raises_modulus_error ? "raises the small-strain modulus error" : std::string("")) + " (" +
                  errors_words() + "): it does not explain the data." + gain_words() +
                  " The missing effect is not among the candidates, the sample preparation differs, or it shows only "
                  "where nothing was measured; " + base_words + ".";
    coverage_recommendations({&best}, false);
    return s;
  }

  if (strong) {
    std::vector<const RankedEffect*> tied{&best};
    for (const auto* r : ok)
      if (r != &best && rival(*r) && best.delta_criterion - r->delta_criterion < o.runner_up_margin) tied.push_back(r);
    for (const auto& f : fragile)
      if (std::find(tied.begin(), tied.end(), f.rival) == tied.end()) tied.push_back(f.rival);
    std::vector<std::string> names;
    for (const auto* r : tied) names.push_back(ranked_name(*r));
    if (bound_blocks) names.push_back(bounded->effect + " (screened, not excluded: it could gain up to " +
                                      fmt("%.3g", *bounded->optimistic_delta) + ")");
    v.kind = "ambiguous";
    std::string why = gap < o.runner_up_margin
                          ? "the runner-up is only " + fmt("%.3g", gap) + " behind (margin " + fmt("%.3g", o.runner_up_margin) + ")"
                          : std::string();
    for (const auto& f : fragile) {
      const std::string rn = ranked_name(*f.rival);
      why += (why.empty() ? "" : "; ") + std::string("the lead over ") + rn + " (" +
             fmt("%.3g", best.delta_criterion - f.rival->delta_criterion) + ") rests on " + f.experiment + ": without it " + rn +
             " fits better by " + fmt("%.3g", -f.lead_without);
    }
    v.statement = "No effect is resolved: " + join(names, " and ") + " all improve the fit beyond the noise (best " +
                  criterion_name(o.criterion) + " gain " + fmt("%.3g", best.delta_criterion) + discrepancy_words +
                  ") but cannot be told apart: " + why + ".";
    coverage_recommendations(tied, true);
    if (v.recommendations.empty()) {
      if (gap > 0.0) noise_recommendations(v.recommendations, gap, o.runner_up_margin, baseline, 0);
      else
        v.statement += " They fit these observables equally well.";
      // A lead larger than the margin that rests on one experiment: less noise everywhere is
      // not what it lacks (the "factor" would be below 1), other experiments like it are.
      for (const auto& f : fragile)
        add_unique(v.recommendations,
                   {"repeat_experiment", "repeat " + f.experiment + ", or test more conditions near it: the lead over " +
                                             ranked_name(*f.rival) + " rests on it alone"});
      coverage_recommendations(tied, false);
    }
    return s;
  }

  if (gain > chance) {
    v.kind = "improvement_within_noise";
    v.statement = "No effect is resolved: the best candidate, " + name + ", improves -2 ln L by " + fmt("%.3g", gain) +
                  " but after charging for its " + std::to_string(best.n_parameters) + " parameter(s)" +
                  (dispersion > 1.0 ? " and dividing by the model discrepancy " + fmt("%.3g", dispersion) : std::string()) +
                  " the " + criterion_name(o.criterion) + " gain is " + fmt("%.3g", best.delta_criterion) +
                  ", below the threshold " + fmt("%.3g", o.resolve_threshold) + ": the improvement is within the " +
                  (dispersion > 1.0 ? "noise and the model's discrepancy" : "seed noise") + "; " + base_words + ".";
    noise_recommendations(v.recommendations, gain / dispersion, o.resolve_threshold + charge, baseline, best.n_parameters);
    coverage_recommendations(ok, false);
    return s;
  }

  v.kind = base_fits ? "model_fits_within_noise" : "no_candidate_explains_misfit";
  if (base_fits)
    v.statement = "No effect is resolved: the base model already agrees with the measurements within the noise (" +
                  base_words + "), and no candidate improves it by more than fitting its parameters to noise would (best: " +
                  name + ", -2 ln L gain " + fmt("%.3g", gain) + ").";
  else
    v.statement = "No effect is resolved: the base model misses the measurements beyond the noise (" + base_words +
                  "), but no candidate explains the misfit (best: " + name + ", -2 ln L gain " + fmt("%.3g", gain) +
                  "). The missing effect is not among the candidates, or shows only where nothing was measured.";
  coverage_recommendations(ok, false);
  return s;
}

}  // namespace

Selection select_effect(const FitSummary& baseline, const std::vector<CandidateFit>& candidates,
                        const DataCoverage& cov, const SelectionOptions& o) {
  Selection s = select_effect_rules(baseline, candidates, cov, o);
  Verdict& v = s.verdict;
  if (v.resolved) return s;
  // Whatever the reason nothing was resolved: a base model that misses the data beyond the
  // noise on a dataset without the initial packing fraction may be prepared differently, and
  // only the measured phi can tell (a loose sample contracts where a dense one dilates).
  const bool base_misses = s.baseline_p_value < o.fit_alpha;
  if (base_misses && cov.n_packing_measured < cov.n_experiments && v.kind != "preparation_differs")
    add_unique(v.recommendations, {"initial packing fraction (density at the start of shear) of every sample",
                                   "the base model misses beyond noise and the dataset does not say how densely the samples "
                                   "were packed: a preparation difference cannot be ruled out (docs/calibration.md, section 5a)"});
  // A candidate left unfitted whose bound could still reach the threshold: say so, the
  // verdict is then incomplete rather than negative.
  const RankedEffect* open = nullptr;
  for (const auto& r : s.ranking)
    if (r.status == "screened_out" && r.optimistic_delta && *r.optimistic_delta >= o.resolve_threshold &&
        (!open || *r.optimistic_delta > *open->optimistic_delta))
      open = &r;
  if (open)
    v.statement += " Not tested on the full design: " + open->effect + " (its screening bound, " +
                   fmt("%.3g", *open->optimistic_delta) + ", could reach the threshold; " + open->message +
                   "): the verdict is incomplete (diagnose --max-refined / --max-pairs fit more candidates).";
  // The base model fits within the noise and candidates stopped at screening could gain
  // something, only not enough: say, for each of them, how much less noise would let the data
  // decide it (an effect below the noise of this design, e.g. weak capillary bridges, is not
  // "absent"). Every candidate with a positive bound is named, largest bound first: the one
  // with the largest bound is not necessarily the hidden one (capillary bridges at 5-20 kPa
  // bound 2.3 while cohesion, a mimic, bounds 6.93), and each needs its own reduction.
  if (v.kind == "model_fits_within_noise" && baseline.n_bins > 0) {
    std::vector<const RankedEffect*> weak;
    for (const auto& r : s.ranking)
      if (r.status == "screened_out" && r.effects.size() == 1 && r.optimistic_delta && *r.optimistic_delta > 0.0 &&
          *r.optimistic_delta < o.resolve_threshold)
        weak.push_back(&r);
    std::stable_sort(weak.begin(), weak.end(), [](const RankedEffect* a, const RankedEffect* b) {
      return *a->optimistic_delta > *b->optimistic_delta;
    });
    for (const auto* w : weak) {
      const double charge = information_criterion(0.0, w->n_parameters, baseline.n_bins, o.criterion);
      std::vector<Recommendation> less_noise;
      noise_recommendations(less_noise, *w->optimistic_delta + charge, o.resolve_threshold + charge, baseline,
                            w->n_parameters);
      // One entry per candidate (not deduplicated by measurement: each names its own amount).
      for (auto& r : less_noise)
        v.recommendations.push_back({r.measurement, "to decide " + w->effect + " (at this design it could gain at most " +
                                                        fmt("%.3g", *w->optimistic_delta) + ", below the threshold " +
                                                        fmt("%.3g", o.resolve_threshold) + "): " + r.reason});
    }
  }
  return s;
}

json to_json(const FitSummary& f) {
  json experiments = json::array();
  for (const auto& e : f.experiments)
    experiments.push_back({{"id", e.id}, {"chi2", e.chi2}, {"n_bins", e.n_bins}, {"stress_rmse_rel", e.stress_rmse_rel}});
  return {{"neg2_log_likelihood", f.neg2_log_likelihood},
          {"chi2", f.chi2},
          {"n_bins", f.n_bins},
          {"stress_rmse_rel", f.stress_rmse_rel},
          {"volumetric_rmse", f.volumetric_rmse ? json(*f.volumetric_rmse) : json(nullptr)},
          {"modulus_rmse_rel", f.modulus_rmse_rel ? json(*f.modulus_rmse_rel) : json(nullptr)},
          {"modulus_noise_rel", f.modulus_noise_rel ? json(*f.modulus_noise_rel) : json(nullptr)},
          {"chi2_by_observable", f.chi2_by_observable},
          {"n_replicates", f.n_replicates},
          {"noise_budget",
           {{"simulation_seeds", f.noise.simulation_seeds},
            {"measured_sample", f.noise.measured_sample},
            {"measurement", f.noise.measurement}}},
          {"experiments", experiments}};
}

json to_json(const Selection& s) {
  json ranking = json::array();
  for (const auto& r : s.ranking) {
    json experiments = json::array();
    for (const auto& x : r.experiments)
      experiments.push_back({{"id", x.id},
                             {"chi2_before", x.chi2_before},
                             {"chi2_after", x.chi2_after},
                             {"n_bins", x.n_bins},
                             {"p_before", x.p_before},
                             {"p_after", x.p_after},
                             {"p_after_adjusted", x.p_after_adjusted},
                             {"error_before", x.error_before},
                             {"error_after", x.error_after},
                             {"misfit_before", x.misfit_before},
                             {"misfit_after", x.misfit_after},
                             {"change", change_name(x.change)}});
    ranking.push_back({{"effect", r.effect},
                       {"effects", r.effects},
                       {"parameters", r.parameters},
                       {"n_parameters", r.n_parameters},
                       {"status", r.ok ? "ok" : r.status},
                       {"stage", r.status},
                       {"optimistic_delta_criterion", r.optimistic_delta ? json(*r.optimistic_delta) : json(nullptr)},
                       {"delta_criterion_unscaled", finite_or_null(r.delta_criterion_unscaled)},
                       {"gain_from", r.gain_from},
                       {"gain_share", r.gain_share},
                       {"lowers_stress_error", r.lowers_stress_error},
                       {"raises_stress_error", r.raises_stress_error},
                       {"raises_modulus_error", r.raises_modulus_error},
                       {"remaining_failures", r.remaining_failures},
                       {"at_range_edge", r.at_range_edge},
                       {"packing_shift", {{"experiment", r.packing_shift_experiment}, {"shift", r.packing_shift},
                                          {"z", std::isfinite(r.packing_shift_z) ? json(r.packing_shift_z) : json(nullptr)}}},
                       {"message", r.message},
                       {"error_before", r.error_before},
                       {"error_after", finite_or_null(r.error_after)},
                       {"volumetric_error_before", r.volumetric_error_before ? json(*r.volumetric_error_before) : json(nullptr)},
                       {"volumetric_error_after", r.volumetric_error_after ? json(*r.volumetric_error_after) : json(nullptr)},
                       {"modulus_error_before", r.modulus_error_before ? json(*r.modulus_error_before) : json(nullptr)},
                       {"modulus_error_after", r.modulus_error_after ? json(*r.modulus_error_after) : json(nullptr)},
                       {"misfit_before", r.misfit_before},
                       {"misfit_after", finite_or_null(r.misfit_after)},
                       {"criterion", finite_or_null(r.criterion)},
                       {"delta_criterion", finite_or_null(r.delta_criterion)},
                       {"fixes", r.fixes},
                       {"leaves", r.leaves},
                       {"worsens", r.worsens},
                       {"experiments", experiments}});
  }
  json recs = json::array();
  for (const auto& r : s.verdict.recommendations) recs.push_back({{"measurement", r.measurement}, {"reason", r.reason}});
  return {{"criterion", criterion_name(s.criterion)},
          {"dispersion", s.dispersion},
          {"baseline",
           {{"criterion", s.baseline_criterion}, {"p_value", s.baseline_p_value}, {"fit", to_json(s.baseline)}}},
          {"ranking", ranking},
          {"verdict",
           {{"resolved", s.verdict.resolved},
            {"effect", s.verdict.resolved ? json(s.verdict.effect) : json(nullptr)},
            {"kind", s.verdict.kind},
            {"statement", s.verdict.statement},
            {"recommendations", recs}}}};
}

}  // namespace granevo::calibration
