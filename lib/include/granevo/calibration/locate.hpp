#pragma once
/// Where a model fails: experiments and (experiment, window) regimes ranked by error, and
/// signed residuals regressed on experiment features (confining pressure, shape descriptors,
/// strain level) so that systematic trends are found, tested and named in plain words.
///   auto features = experiment_features(dataset);
///   FailureReport report = locate_failures(comparison, features);
///   for (const auto& t : report.trends) if (t.significant) std::cout << t.statement << '\n';
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "granevo/calibration/comparison.hpp"
#include "granevo/calibration/dataset.hpp"
#include "granevo/calibration/stats.hpp"

namespace granevo::calibration {

/// Numbers describing one experiment, by name: confining_pressure_Pa, n_particles, n_spheres,
/// aspect_ratio, contacts, radius_of_gyration_per_radius (centres' radius of gyration over
/// the sphere radius) and, for trimers only, bond_angle_deg (from geometry::describe); with a
/// measured initial state, initial_packing_fraction.
using FeatureValues = std::map<std::string, double>;

[[nodiscard]] FeatureValues experiment_features(const Experiment& experiment);
/// One entry per experiment, keyed by experiment id.
[[nodiscard]] std::map<std::string, FeatureValues> experiment_features(const Dataset& dataset);

/// A plain-words name and unit for a feature or residual quantity ("confining pressure", "Pa").
struct Label {
  std::string words;
  std::string unit;
};
[[nodiscard]] Label feature_label(const std::string& feature);
[[nodiscard]] Label quantity_label(const std::string& quantity);

struct RankedExperiment {
  std::string id;
  double stress_rmse_rel = 0.0;
  double chi2_per_bin = 0.0;  ///< misfit chi2 / bins: ~1 means within noise
  double p_value = 1.0;       ///< misfit goodness of fit
};

struct RankedRegime {
  std::string id;
  std::string window;
  double stress_rmse_rel = 0.0;
  double stress_bias_rel = 0.0;
};

/// A residual quantity tested against one feature. Quantities (signed, simulated - measured):
/// modulus_rel_error, peak_rel_error, stress_bias_rel, volumetric_bias, unload_reload_rel_error
/// (the first compared cycle; only where the data have cycles) (one value per
/// experiment; regressed on every varying feature, weights 1 / noise variance where known,
/// else 1) and stress_bin_bias_rel (per misfit bin: (simulated - measured) / RMS measured
/// deviator, against strain_level). Feature "mean" tests a constant offset: fit.intercept is
/// the weighted mean residual, fit.slope_se its standard error, from the scatter between
/// experiments. For strain_level each experiment's bins give a slope and the mean slope is
/// tested against the scatter of the slopes between experiments (n = experiments), since the
/// bins of one experiment share its packing's noise.
struct Trend {
  std::string quantity;
  std::string feature;
  RegressionResult fit;
  double p_adjusted = 1.0;  ///< Holm-adjusted over all trends tested
  bool significant = false;
  std::string statement;    ///< plain words, e.g. "modulus is under-predicted, more so at higher confining pressure: ..."
};

/// Two features whose values are nearly collinear across the dataset (|r| >= threshold):
/// trends on one cannot be told apart from trends on the other.
struct Collinearity {
  std::string feature_a;
  std::string feature_b;
  double r = 0.0;
};

struct LocateOptions {
  double alpha = 0.05;            ///< family-wise error rate for trends (Holm)
  int min_points = 4;             ///< points needed to test a trend
  double collinear_r = 0.9;
  int max_ranked_regimes = 20;
  void validate() const;
};

struct FailureReport {
  std::vector<RankedExperiment> experiments;  ///< worst first
  std::vector<RankedRegime> regimes;          ///< worst first, at most max_ranked_regimes
  std::vector<Trend> trends;                  ///< significant first, then by p
  std::vector<Collinearity> collinear;
  std::vector<std::string> statements;        ///< the significant trends' statements
};

/// Ranks and regresses. `features` is keyed by experiment id (experiment_features(dataset));
/// experiments missing a feature are left out of that feature's regressions. A feature that
/// does not vary across the experiments is not tested.
[[nodiscard]] FailureReport locate_failures(const DatasetComparison& comparison,
                                            const std::map<std::string, FeatureValues>& features,
                                            const LocateOptions& options = {});

/// The sentence for one fitted trend (exposed for tests and reports).
[[nodiscard]] std::string describe_trend(const std::string& quantity, const std::string& feature,
                                         const RegressionResult& fit, double p_adjusted);

[[nodiscard]] nlohmann::json to_json(const RegressionResult& r);
[[nodiscard]] nlohmann::json to_json(const FailureReport& report);

}  // namespace granevo::calibration
