#include "granevo/calibration/locate.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <numbers>
#include <set>

#include "granevo/error.hpp"
#include "granevo/geometry/descriptors.hpp"

namespace granevo::calibration {

using nlohmann::json;

namespace {

const std::string kMeanFeature = "mean";

std::string format(const char* fmt, double v) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, fmt, v);
  return buffer;
}

std::string format_feature_value(const std::string& feature, double v) {
  const Label label = feature_label(feature);
  if (label.unit == "Pa") {
    if (std::fabs(v) >= 1e6) return format("%.3g MPa", v / 1e6);
    if (std::fabs(v) >= 1e3) return format("%.3g kPa", v / 1e3);
    return format("%.3g Pa", v);
  }
  if (feature == "strain_level") return format("%.3g %%", 100.0 * v);
  if (label.unit.empty()) return format("%.3g", v);
  return format("%.3g", v) + " " + label.unit;
}

struct Sample {
  std::vector<double> x, y, w;
  std::vector<std::size_t> group;  // experiment index, for within-experiment regressions
  bool all_weighted = true;
};

// A strain-level trend tested across experiments: each experiment's bins give their own
// weighted slope of residual on strain; the mean slope is tested against the scatter of the
// slopes between experiments (Student t, n_experiments - 1 dof), because bins within one
// experiment share its packing's noise and are not independent.
std::optional<RegressionResult> across_experiment_slopes(const Sample& s) {
  std::map<std::size_t, Sample> groups;
  for (std::size_t i = 0; i < s.x.size(); ++i) {
    auto& g = groups[s.group[i]];
    g.x.push_back(s.x[i]);
    g.y.push_back(s.y[i]);
    g.w.push_back(s.w[i]);
  }
  std::vector<double> slopes, intercepts;
  for (const auto& [id, g] : groups)
    if (auto r = weighted_linear_regression(g.x, g.y, g.w)) {
      slopes.push_back(r->slope);
      intercepts.push_back(r->intercept);
    }
  if (slopes.size() < 3) return std::nullopt;
  const SampleStats st = sample_stats(slopes);
  RegressionResult r;
  r.n = st.n;
  r.slope = st.mean;
  r.intercept = sample_stats(intercepts).mean;
  r.slope_se = st.se();
  r.x_min = *std::min_element(s.x.begin(), s.x.end());
  r.x_max = *std::max_element(s.x.begin(), s.x.end());
  double ssr = 0.0, sst = 0.0, sw = 0.0, swy = 0.0;
  for (std::size_t i = 0; i < s.x.size(); ++i) sw += s.w[i], swy += s.w[i] * s.y[i];
  for (std::size_t i = 0; i < s.x.size(); ++i) {
    ssr += s.w[i] * std::pow(s.y[i] - r.predict(s.x[i]), 2);
    sst += s.w[i] * std::pow(s.y[i] - swy / sw, 2);
  }
  r.r_squared = sst > 0.0 ? std::clamp(1.0 - ssr / sst, 0.0, 1.0) : 0.0;
  if (r.slope_se > 0.0) {
    r.t = r.slope / r.slope_se;
    r.p_value = student_t_two_sided_p(r.t, st.n - 1.0);
  } else {
    r.t = r.slope == 0.0 ? 0.0 : std::copysign(std::numeric_limits<double>::infinity(), r.slope);
    r.p_value = r.slope == 0.0 ? 1.0 : 0.0;
  }
  return r;
}

// A constant offset: the weighted mean residual over experiments and its standard error
// from their scatter (Student t, n - 1 dof). Stored as intercept = mean, slope = 0,
// slope_se = standard error of the mean.
std::optional<RegressionResult> mean_offset(const Sample& s) {
  const std::size_t n = s.x.size();
  if (n < 3) return std::nullopt;
  double sw = 0.0, swy = 0.0;
  for (std::size_t i = 0; i < n; ++i) sw += s.w[i], swy += s.w[i] * s.y[i];
  if (!(sw > 0.0)) return std::nullopt;
  RegressionResult r;
  r.n = static_cast<int>(n);
  r.intercept = swy / sw;
  double ss = 0.0;
  for (std::size_t i = 0; i < n; ++i) ss += s.w[i] * std::pow(s.y[i] - r.intercept, 2);
  r.slope_se = std::sqrt(ss / (static_cast<double>(n) - 1.0) / sw);
  r.x_min = r.x_max = 0.0;
  if (r.slope_se > 0.0) {
    r.t = r.intercept / r.slope_se;
    r.p_value = student_t_two_sided_p(r.t, static_cast<double>(n) - 1.0);
  } else {
    r.t = r.intercept == 0.0 ? 0.0 : std::copysign(std::numeric_limits<double>::infinity(), r.intercept);
    r.p_value = r.intercept == 0.0 ? 1.0 : 0.0;
  }
  return r;
}

}  // namespace

FeatureValues experiment_features(const Experiment& experiment) {
  const geometry::Descriptors d = geometry::describe(experiment.shape);
  FeatureValues f = {{"confining_pressure_Pa", experiment.confining_pressure_Pa},
                     {"n_particles", static_cast<double>(experiment.n_particles)},
                     {"n_spheres", static_cast<double>(d.n_spheres)},
                     {"aspect_ratio", d.aspect_ratio},
                     {"contacts", static_cast<double>(d.contacts)},
                     {"radius_of_gyration_per_radius", d.radius_of_gyration / d.sphere_radius}};
  if (d.bond_angle_rad) f["bond_angle_deg"] = *d.bond_angle_rad * 180.0 / std::numbers::pi;
  if (experiment.initial_density) f["initial_packing_fraction"] = experiment.initial_density->packing_fraction();
  return f;
}

std::map<std::string, FeatureValues> experiment_features(const Dataset& dataset) {
  std::map<std::string, FeatureValues> out;
  for (const auto& e : dataset.experiments) out[e.id] = experiment_features(e);
  return out;
}

Label feature_label(const std::string& feature) {
  static const std::map<std::string, Label> labels = {
      {"confining_pressure_Pa", {"confining pressure", "Pa"}},
      {"n_particles", {"number of particles", ""}},
      {"n_spheres", {"spheres per particle", ""}},
      {"aspect_ratio", {"aspect ratio", ""}},
      {"contacts", {"contacts within a particle", ""}},
      {"radius_of_gyration_per_radius", {"radius of gyration (in sphere radii)", ""}},
      {"bond_angle_deg", {"bond angle", "deg"}},
      {"initial_packing_fraction", {"measured initial packing fraction", ""}},
      {"strain_level", {"axial strain", ""}}};
  const auto it = labels.find(feature);
  return it != labels.end() ? it->second : Label{feature, ""};
}

Label quantity_label(const std::string& quantity) {
  static const std::map<std::string, Label> labels = {
      {"modulus_rel_error", {"the small-strain modulus", "relative"}},
      {"peak_rel_error", {"the peak deviator stress", "relative"}},
      {"stress_bias_rel", {"the deviator stress over the curve", "relative"}},
      {"stress_bin_bias_rel", {"the deviator stress", "relative"}},
      {"volumetric_bias", {"the volumetric strain (compaction positive)", "strain"}},
      {"unload_reload_rel_error", {"the unload-reload modulus", "relative"}}};
  const auto it = labels.find(quantity);
  return it != labels.end() ? it->second : Label{quantity, ""};
}

void LocateOptions::validate() const {
  if (!(alpha > 0.0 && alpha < 1.0)) throw InputError("locate.alpha", "must be in (0, 1)", to_message(alpha));
  if (min_points < 3) throw InputError("locate.min_points", "must be >= 3", std::to_string(min_points));
  if (!(collinear_r > 0.0 && collinear_r <= 1.0))
    throw InputError("locate.collinear_r", "must be in (0, 1]", to_message(collinear_r));
  if (max_ranked_regimes < 0) throw InputError("locate.max_ranked_regimes", "must be >= 0", std::to_string(max_ranked_regimes));
}

std::string describe_trend(const std::string& quantity, const std::string& feature, const RegressionResult& fit,
                           double p_adjusted) {
  const Label q = quantity_label(quantity), f = feature_label(feature);
  const double lo = fit.predict(fit.x_min), hi = fit.predict(fit.x_max);
  const std::string unit = q.unit == "strain" ? " %% strain" : " %%";
  auto pct = [&](double v) { return format(("%+.3g" + unit).c_str(), 100.0 * v); };
  if (feature == kMeanFeature)
    return q.words + " is " + (fit.intercept < 0.0 ? "under" : "over") + "-predicted by " +
           format(("%.3g" + unit).c_str(), 100.0 * std::fabs(fit.intercept)) + " on average over " +
           std::to_string(fit.n) + " experiments (+- " + format(("%.2g" + unit).c_str(), 100.0 * fit.slope_se) +
           ", p = " + format("%.2g", fit.p_value) + ", Holm-adjusted p = " + format("%.2g", p_adjusted) + ")";
  std::string s = q.words + " is ";
  if (lo <= 0.0 && hi <= 0.0)
    s += std::string("under-predicted, ") + (std::fabs(hi) > std::fabs(lo) ? "increasingly" : "decreasingly") +
         " with " + f.words;
  else if (lo >= 0.0 && hi >= 0.0)
    s += std::string("over-predicted, ") + (std::fabs(hi) > std::fabs(lo) ? "increasingly" : "decreasingly") +
         " with " + f.words;
  else if (lo > 0.0)
    s += "over-predicted at low " + f.words + " and under-predicted at high " + f.words;
  else
    s += "under-predicted at low " + f.words + " and over-predicted at high " + f.words;
  s += ": " + pct(lo) + " at " + format_feature_value(feature, fit.x_min) + " to " + pct(hi) + " at " +
       format_feature_value(feature, fit.x_max);
  const std::string per = feature == "strain_level" ? "per unit strain" : "per " + (f.unit.empty() ? "unit" : f.unit);
  s += " (slope " + format("%.3g", fit.slope) + " " + per + " +- " + format("%.2g", fit.slope_se) + ", p = " +
       format("%.2g", fit.p_value) + ", Holm-adjusted p = " + format("%.2g", p_adjusted) + ", R^2 = " +
       format("%.2f", fit.r_squared) + ", n = " + std::to_string(fit.n) + ")";
  return s;
}

FailureReport locate_failures(const DatasetComparison& comparison,
                              const std::map<std::string, FeatureValues>& features, const LocateOptions& options) {
  options.validate();
  FailureReport report;
  for (const auto& e : comparison.experiments)
    report.experiments.push_back({e.id, e.stress_rmse_rel,
                                  e.misfit.n_bins > 0 ? e.misfit.chi2 / e.misfit.n_bins : 0.0, e.misfit.p_value});
  std::stable_sort(report.experiments.begin(), report.experiments.end(),
                   [](const auto& a, const auto& b) { return a.stress_rmse_rel > b.stress_rmse_rel; });
  for (const auto& e : comparison.experiments)
    for (const auto& w : e.windows)
      if (w.stress_rmse_rel) report.regimes.push_back({e.id, w.window.name, *w.stress_rmse_rel, w.stress_bias_rel.value_or(0.0)});
  std::stable_sort(report.regimes.begin(), report.regimes.end(),
                   [](const auto& a, const auto& b) { return a.stress_rmse_rel > b.stress_rmse_rel; });
  if (report.regimes.size() > static_cast<std::size_t>(options.max_ranked_regimes))
    report.regimes.resize(static_cast<std::size_t>(options.max_ranked_regimes));

  // Features that vary across the experiments.
  std::set<std::string> names;
  for (const auto& [id, f] : features)
    for (const auto& [name, v] : f) names.insert(name);
  std::vector<std::string> varying;
  for (const auto& name : names) {
    std::set<double> values;
    for (const auto& e : comparison.experiments)
      if (auto it = features.find(e.id); it != features.end())
        if (auto v = it->second.find(name); v != it->second.end()) values.insert(v->second);
    if (values.size() >= 2) varying.push_back(name);
  }

  struct Candidate {
    std::string quantity, feature;
    RegressionResult fit;
  };
  std::vector<Candidate> candidates;
  auto per_experiment = [&](const std::string& quantity,
                            const std::function<std::optional<std::pair<double, std::optional<double>>>(
                                const ExperimentComparison&)>& value) {
    {
      Sample s;
      for (const auto& e : comparison.experiments) {
        const auto v = value(e);
        if (!v) continue;
        s.x.push_back(0.0);
        s.y.push_back(v->first);
        const bool weighted = v->second && *v->second > 0.0;
        s.w.push_back(weighted ? 1.0 / (*v->second * *v->second) : 1.0);
        s.all_weighted = s.all_weighted && weighted;
      }
      if (!s.all_weighted) std::fill(s.w.begin(), s.w.end(), 1.0);
      if (static_cast<int>(s.x.size()) >= options.min_points)
        if (auto r = mean_offset(s)) candidates.push_back({quantity, kMeanFeature, *r});
    }
    for (const auto& feature : varying) {
      Sample s;
      for (std::size_t i = 0; i < comparison.experiments.size(); ++i) {
        const auto& e = comparison.experiments[i];
        const auto fit = features.find(e.id);
        if (fit == features.end()) continue;
        const auto fv = fit->second.find(feature);
        if (fv == fit->second.end()) continue;
        const auto v = value(e);
        if (!v) continue;
        s.x.push_back(fv->second);
        s.y.push_back(v->first);
        const bool weighted = v->second && *v->second > 0.0;
        s.w.push_back(weighted ? 1.0 / (*v->second * *v->second) : 1.0);
        s.all_weighted = s.all_weighted && weighted;
      }
      if (static_cast<int>(s.x.size()) < options.min_points) continue;
      if (!s.all_weighted) std::fill(s.w.begin(), s.w.end(), 1.0);
      if (auto r = weighted_linear_regression(s.x, s.y, s.w)) candidates.push_back({quantity, feature, *r});
    }
  };
  per_experiment("modulus_rel_error", [](const ExperimentComparison& e) -> std::optional<std::pair<double, std::optional<double>>> {
    if (!e.modulus.rel_error) return std::nullopt;
    return std::pair{*e.modulus.rel_error, e.modulus.noise_sd};
  });
  per_experiment("peak_rel_error", [](const ExperimentComparison& e) -> std::optional<std::pair<double, std::optional<double>>> {
    if (!e.peak.rel_error) return std::nullopt;
    return std::pair{*e.peak.rel_error, e.peak.noise_sd};
  });
  per_experiment("stress_bias_rel", [](const ExperimentComparison& e) -> std::optional<std::pair<double, std::optional<double>>> {
    return std::pair{e.stress_bias_rel, std::optional<double>()};
  });
  per_experiment("volumetric_bias", [](const ExperimentComparison& e) -> std::optional<std::pair<double, std::optional<double>>> {
    if (!e.volumetric_bias) return std::nullopt;
    return std::pair{*e.volumetric_bias, std::optional<double>()};
  });
  // The first compared unload-reload cycle of each experiment (where the data have cycles).
  per_experiment("unload_reload_rel_error", [](const ExperimentComparison& e) -> std::optional<std::pair<double, std::optional<double>>> {
    for (const auto& c : e.cycles)
      if (c.compared()) return std::pair{*c.modulus.rel_error, c.modulus.noise_sd};
    return std::nullopt;
  });

  // Strain level: the misfit's stress bins of every experiment, tested across experiments.
  {
    Sample s;
    for (std::size_t i = 0; i < comparison.experiments.size(); ++i) {
      const auto& e = comparison.experiments[i];
      for (const auto& b : e.misfit.bins) {
        if (b.observable != "stress" || !(e.deviator_rms_Pa > 0.0)) continue;
        s.x.push_back(b.strain_mean);
        s.y.push_back(b.residual / e.deviator_rms_Pa);
        const double sd = b.sd / e.deviator_rms_Pa;
        s.w.push_back(sd > 0.0 ? 1.0 / (sd * sd) : 1.0);
        s.group.push_back(i);
      }
    }
    if (auto r = across_experiment_slopes(s); r && r->n >= options.min_points)
      candidates.push_back({"stress_bin_bias_rel", "strain_level", *r});
  }

  std::vector<double> p;
  for (const auto& c : candidates) p.push_back(c.fit.p_value);
  const std::vector<double> adjusted = holm_adjust(p);
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    Trend t;
    t.quantity = candidates[i].quantity;
    t.feature = candidates[i].feature;
    t.fit = candidates[i].fit;
    t.p_adjusted = adjusted[i];
    t.significant = adjusted[i] < options.alpha;
    t.statement = describe_trend(t.quantity, t.feature, t.fit, t.p_adjusted);
    report.trends.push_back(std::move(t));
  }
  std::stable_sort(report.trends.begin(), report.trends.end(), [](const Trend& a, const Trend& b) {
    if (a.significant != b.significant) return a.significant;
    return a.fit.p_value < b.fit.p_value;
  });
  for (const auto& t : report.trends)
    if (t.significant) report.statements.push_back(t.statement);

  for (std::size_t a = 0; a < varying.size(); ++a)
    for (std::size_t b = a + 1; b < varying.size(); ++b) {
      std::vector<double> xa, xb;
      for (const auto& e : comparison.experiments) {
        const auto it = features.find(e.id);
        if (it == features.end()) continue;
        const auto fa = it->second.find(varying[a]), fb = it->second.find(varying[b]);
        if (fa == it->second.end() || fb == it->second.end()) continue;
        xa.push_back(fa->second);
        xb.push_back(fb->second);
      }
      if (auto r = correlation(xa, xb); r && std::fabs(*r) >= options.collinear_r)
        report.collinear.push_back({varying[a], varying[b], *r});
    }
  return report;
}

json to_json(const RegressionResult& r) {
  auto finite = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  return {{"n", r.n},         {"intercept", r.intercept}, {"slope", r.slope},        {"slope_se", r.slope_se},
          {"t", finite(r.t)}, {"p_value", r.p_value},     {"r_squared", r.r_squared}, {"x_min", r.x_min},
          {"x_max", r.x_max}};
}

json to_json(const FailureReport& report) {
  json experiments = json::array(), regimes = json::array(), trends = json::array(), collinear = json::array();
  for (const auto& e : report.experiments)
    experiments.push_back({{"id", e.id}, {"stress_rmse_rel", e.stress_rmse_rel}, {"chi2_per_bin", e.chi2_per_bin},
                           {"p_value", e.p_value}});
  for (const auto& r : report.regimes)
    regimes.push_back({{"id", r.id}, {"window", r.window}, {"stress_rmse_rel", r.stress_rmse_rel},
                       {"stress_bias_rel", r.stress_bias_rel}});
  for (const auto& t : report.trends)
    trends.push_back({{"quantity", t.quantity},
                      {"feature", t.feature},
                      {"fit", to_json(t.fit)},
                      {"p_adjusted", t.p_adjusted},
                      {"significant", t.significant},
                      {"statement", t.statement}});
  for (const auto& c : report.collinear)
    collinear.push_back({{"feature_a", c.feature_a}, {"feature_b", c.feature_b}, {"r", c.r}});
  return {{"experiments_by_error", experiments},
          {"regimes_by_error", regimes},
          {"trends", trends},
          {"collinear_features", collinear},
          {"statements", report.statements}};
}

}  // namespace granevo::calibration
