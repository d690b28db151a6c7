#pragma once
/// Model versus measurement for triaxial curves: error metrics per experiment and per strain
/// window, the small-strain modulus and peak strength compared with one estimator on both
/// sides, and a noise-aware misfit (a Gaussian synthetic likelihood over strain bins whose
/// covariance comes from the simulation's seed-to-seed scatter plus measurement noise).
///   auto band = make_band(replicates, experiment.curve.axial_strain);
///   ExperimentComparison c = compare_experiment(experiment, band, options);
///   c.stress_rmse_rel, c.modulus.rel_error, c.misfit.chi2
/// The statistics are explained in docs/calibration.md.
#include <Eigen/Core>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "granevo/calibration/curve.hpp"
#include "granevo/calibration/dataset.hpp"
#include "granevo/calibration/stats.hpp"

namespace granevo::calibration {

/// A strain range [lower, upper] (both ends included) over which errors are reported.
struct StrainWindow {
  std::string name;
  double lower = 0.0;
  double upper = 0.0;
  [[nodiscard]] bool contains(double strain) const { return strain >= lower && strain <= upper; }
};

/// small [0, 0.5 %], mid [0.5 %, 2 %], large [2 %, 4 %].
[[nodiscard]] std::vector<StrainWindow> default_windows();

/// Estimates the small-strain modulus dq/d(eps_a) in Pa from one curve given as axial strain
/// and deviator stress q = sigma_a - sigma_c; nullopt when it cannot (too few points). The
/// same estimator is applied to the measured curve and to every simulated replicate at the
/// same strains; the DEM module can share or replace it.
using ModulusEstimator =
    std::function<std::optional<double>(const std::vector<double>& strain, const std::vector<double>& deviator_Pa)>;

/// Least-squares slope of y on strain over the points with lower <= strain <= upper (with a
/// free intercept, so a seating offset does not bias it); nullopt with fewer than 2 distinct
/// strains in the window.
[[nodiscard]] std::optional<double> least_squares_slope(const std::vector<double>& strain,
                                                        const std::vector<double>& y, double lower, double upper);
/// The default estimator: least_squares_slope over [lower, upper] (default 0-0.25 %, the
/// triaxial engine's default modulus window).
[[nodiscard]] ModulusEstimator least_squares_modulus(double lower = 0.0, double upper = 0.0025);

/// The unload-reload modulus of one cycle: least-squares slope (free intercept) of the
/// deviator on axial strain over the cycle's points (reversal, unloading and reloading
/// branches, cycle_points order): the slope of the loop's axis, which uses every point and
/// does not hang on a single reading at the reversal. nullopt with fewer than 3 points or no
/// strain spread.
[[nodiscard]] std::optional<double> unload_reload_modulus(const std::vector<double>& strain, const std::vector<double>& deviator_Pa);

/// How the noise-aware misfit is formed (docs/calibration.md, "The misfit").
struct MisfitOptions {
  /// Strain bin edges; bin j is [e_j, e_j+1) (the last one closed). Points below the first
  /// or above the last edge go into one extra bin on that side, so no point is left out.
  std::vector<double> bin_edges = {0.0, 0.0025, 0.005, 0.01, 0.02, 0.03, 0.04};
  /// Variance of the measured sample's own packing-to-packing scatter, in units of one
  /// simulated replicate's variance. 1: the measured curve is one packing like one simulated
  /// seed (synthetic data, or a lab sample of the simulated size); N_sim/N_lab for a larger
  /// lab sample; 1/M when the measured curve averages M samples; 0 to ignore it.
  double measured_sample_variance_factor = 1.0;
  /// Shrinkage of the bins' seed correlations towards 0, in [0, 1]; unset = estimated from
  /// the replicates (Schaefer-Strimmer).
  std::optional<double> correlation_shrinkage;
  /// Every bin's variance is at least (variance_floor_rel x scale)^2, scale = RMS of the
  /// measured deviator (stress) or of the measured volumetric strain (at least 1e-4).
  double variance_floor_rel = 1e-3;
  /// Include volumetric strain bins where both sides have it.
  bool use_volumetric_strain = true;
  /// Include one feature per unload-reload cycle (its modulus) where the measurement has the
  /// cycle and every replicate simulated it.
  bool use_unload_reload = true;
  /// Estimate the seed covariance from all experiments with the same bins together (E (K - 1)
  /// degrees of freedom instead of K - 1), each bin's replicate scatter taken relative to a
  /// magnitude: for stress hypot(the bin's simulated mean deviator, pooling_scale_floor x the
  /// experiment's RMS deviator), for volumetric strain (which crosses zero) the experiment's
  /// RMS volumetric strain. Off: every experiment's covariance from its own K replicates
  /// (sensible only with K well above the number of bins).
  bool pool_across_experiments = true;
  double pooling_scale_floor = 0.1;
  /// Inflate the estimated seed covariance by dof / (dof - m_eff - 1) (the bias of the
  /// inverse of an estimated covariance; m_eff = 1 + (1 - lambda)(m - 1)), so that chi2 is
  /// not overconfident when the covariance comes from few replicates.
  bool correct_estimated_covariance = true;
};

struct ComparisonOptions {
  std::vector<StrainWindow> windows = default_windows();
  ModulusEstimator modulus = least_squares_modulus();
  std::string modulus_estimator_name = "least_squares_slope_0_0.0025";
  MisfitOptions misfit;
  /// Draws of the measurement noise used to propagate it into the modulus and peak.
  int noise_draws = 64;
  /// |z| of the initial packing fraction (simulated mean - measured over its noise) beyond
  /// which the sample preparation is said to differ.
  double packing_z_threshold = 3.0;
  /// Matched points a cycle needs on every replicate to be compared.
  int min_cycle_points = 3;

  /// Throws InputError naming the option ("comparison.windows[1].upper: must be > lower, ...").
  void validate() const;
};

/// Error metrics over one window. Relative values divide by the RMS of the measured deviator
/// in the window; bias is the mean signed residual (simulated - measured), relative the same way.
struct WindowMetrics {
  StrainWindow window;
  int n_points = 0;
  std::optional<double> stress_rmse_Pa;
  std::optional<double> stress_rmse_rel;
  std::optional<double> stress_bias_rel;
  std::optional<double> volumetric_rmse;
  std::optional<double> volumetric_bias;
};

/// A scalar read off each curve (modulus, peak deviator): measured value, simulated mean and
/// seed scatter over replicates, signed relative error (simulated - measured) / measured, and
/// its noise: noise_sd is the standard deviation of the relative error expected from seed
/// scatter (sd^2 / K), the measured sample's scatter (c sd^2) and measurement noise
/// together; z = rel_error / noise_sd. In a dataset comparison sd is pooled_sd: the
/// coefficient of variation pooled over experiments times this experiment's simulated mean.
struct ScalarComparison {
  std::optional<double> measured;
  SampleStats simulated;
  std::optional<double> rel_error;
  std::optional<double> noise_sd;
  std::optional<double> z;
  std::optional<double> pooled_sd;
  double measurement_sd = 0.0;  ///< of the measured value, from the measurement uncertainty
};

/// The initial packing fraction phi (solid volume / sample volume at the start of shear),
/// measured against the simulated packings, in absolute terms: difference = simulated mean -
/// measured; noise_sd = sqrt(sd^2 (1/K + c) + u^2) with sd the replicates' (pooled over the
/// dataset's experiments) standard deviation, c the measured sample's own scatter factor and
/// u the measurement uncertainty; z = difference / noise_sd; differs when |z| exceeds
/// ComparisonOptions::packing_z_threshold. Without a measured value only `simulated` is set.
struct PackingComparison {
  std::optional<double> measured;
  double measured_uncertainty = 0.0;
  SampleStats simulated;             ///< over the replicates that report phi
  std::optional<double> pooled_sd;
  std::optional<double> difference;
  std::optional<double> noise_sd;
  std::optional<double> z;
  bool differs = false;
};

/// One measured unload-reload cycle against the simulated ones (the replicate's cycle with
/// the same index), read at the same points (match_cycle_points, common to every replicate).
/// `modulus` is the unload-reload modulus (unload_reload_modulus) with the same noise model as
/// the small-strain modulus; `note` says why a cycle was not compared.
struct CycleComparison {
  int index = 0;
  double reversal_strain = 0.0;  ///< measured
  double amplitude = 0.0;        ///< measured
  int n_points_measured = 0;
  int n_points_compared = 0;
  ScalarComparison modulus;
  std::string note;
  [[nodiscard]] bool compared() const { return modulus.rel_error.has_value(); }
};

/// Whether the simulated packings start where the measured samples did, over a dataset:
/// chi2 = sum of z^2 over the experiments with a measured phi, its p-value, how many
/// experiments differ beyond the threshold, and the statement a report puts first.
struct PreparationCheck {
  int n_measured = 0;
  int n_differ = 0;
  double chi2 = 0.0;
  double p_value = 1.0;
  bool differs = false;
  std::string statement;  ///< empty when nothing was measured
};

/// One bin of the misfit: simulated and measured means of the observable over the measured
/// points in the bin, residual = simulated - measured, sd = sqrt of the bin's variance (all
/// noise sources), z = residual / sd, and the variance split by source.
struct MisfitBin {
  std::string observable;  ///< "stress" (deviator, Pa), "volumetric_strain" or "unload_reload_modulus" (Pa; lower = upper = the reversal strain)
  double lower = 0.0;
  double upper = 0.0;
  int n_points = 0;
  double strain_mean = 0.0;
  double measured = 0.0;
  double simulated = 0.0;
  double residual = 0.0;
  double sd = 0.0;
  double z = 0.0;
  double variance_simulation_seeds = 0.0;  ///< S_bb / K
  double variance_measured_sample = 0.0;   ///< c S_bb
  double variance_measurement = 0.0;       ///< sigma^2 / n_points
};

/// Share of the noise variance (averaged over bins) from each source; sums to 1.
struct NoiseBudget {
  double simulation_seeds = 0.0;
  double measured_sample = 0.0;
  double measurement = 0.0;
};

/// The noise-aware misfit of one experiment (or summed over a dataset):
/// chi2 = r^T Sigma^-1 r, neg2_log_likelihood = chi2 + ln det(2 pi Sigma) (the Gaussian
/// synthetic likelihood, -2 ln L), p_value = P(chi2_n >= chi2) for n = n_bins.
struct Misfit {
  double chi2 = 0.0;
  double neg2_log_likelihood = 0.0;
  int n_bins = 0;
  double p_value = 1.0;
  double shrinkage = 1.0;  ///< correlation shrinkage used (mean over experiments for a dataset)
  /// False when fewer than 2 replicates: the seed noise is then unknown and only measurement
  /// noise and the floor are in Sigma.
  bool noise_known = false;
  NoiseBudget noise;
  std::vector<MisfitBin> bins;
};

/// The noise of one experiment's misfit features: the covariance of one simulated replicate
/// (shrunk, pooled), measurement and floor variances, from K replicates.
struct ExperimentNoise {
  std::string id;
  std::vector<std::string> keys;  ///< observable and strain bin of each feature
  Eigen::MatrixXd replicate_covariance;
  Eigen::VectorXd measurement_variance;
  Eigen::VectorXd floor_variance;
  int n_replicates = 0;
  double shrinkage = 1.0;
  double inflation = 1.0;          ///< correct_estimated_covariance's factor
  double degrees_of_freedom = 0.0; ///< of the (pooled) covariance estimate
  bool known = false;
};

/// The noise model of a dataset comparison. Comparing other models against the same noise
/// model (compare_dataset's reference_noise) keeps a model from buying fit by being noisier
/// or by moving its means where the noise scale is larger (docs/calibration.md).
struct NoiseModel {
  std::vector<ExperimentNoise> experiments;
  [[nodiscard]] const ExperimentNoise* find(const std::string& id) const;
};

struct ExperimentComparison {
  std::string id;
  double confining_pressure_Pa = 0.0;
  int n_replicates = 0;
  int n_points_measured = 0;
  int n_points_compared = 0;  ///< measured points inside every replicate's strain range
  double strain_min_compared = 0.0;
  double strain_max_compared = 0.0;
  double deviator_rms_Pa = 0.0;  ///< RMS of the measured deviator over the compared points
  double stress_rmse_Pa = 0.0;
  double stress_rmse_rel = 0.0;  ///< stress_rmse_Pa / deviator_rms_Pa
  double stress_bias_rel = 0.0;  ///< mean(simulated - measured) / deviator_rms_Pa
  ScalarComparison modulus;      ///< from options.modulus
  ScalarComparison peak;         ///< largest deviator over the compared points
  bool peak_at_end = false;      ///< measured peak at the last compared point (still hardening)
  std::optional<double> volumetric_rmse;
  std::optional<double> volumetric_bias;
  std::vector<WindowMetrics> windows;
  PackingComparison packing;           ///< initial packing fraction
  std::vector<CycleComparison> cycles; ///< one per measured unload-reload cycle
  Misfit misfit;
};

struct DatasetComparison {
  std::vector<ExperimentComparison> experiments;
  /// sqrt(mean over experiments of stress_rmse_rel^2): every experiment counts equally.
  double stress_rmse_rel = 0.0;
  Misfit misfit;  ///< sums over experiments (bins left out)
  NoiseModel noise;  ///< the noise model used (built from these bands, or the reference)
  PreparationCheck preparation;  ///< measured vs simulated initial packing fraction
  /// RMS over experiments and cycles of the unload-reload modulus's relative error; unset
  /// without compared cycles.
  std::optional<double> unload_reload_rel_error_rms;
  [[nodiscard]] const ExperimentComparison& experiment(const std::string& id) const;
};

/// Compares one experiment with its simulated band (make_band on the measured strains).
/// Throws InputError when the band covers no measured point or the measured deviator is zero
/// at every compared point.
[[nodiscard]] ExperimentComparison compare_experiment(const Experiment& experiment, const SimulatedBand& band,
                                                      const ComparisonOptions& options = {});
/// Compares every experiment; bands[i] belongs to dataset.experiments[i]. The misfit's noise
/// comes from these bands (pooled across experiments) or, if given, from reference_noise
/// (another model's comparison.noise); an experiment compared on other bins than the
/// reference is an InputError.
[[nodiscard]] DatasetComparison compare_dataset(const Dataset& dataset, const std::vector<SimulatedBand>& bands,
                                                const ComparisonOptions& options = {},
                                                const NoiseModel* reference_noise = nullptr);
/// The preparation check of a dataset comparison (compare_dataset fills it); `dataset` names
/// the shapes and pressures in the statement: "the sample preparation differs: measured phi
/// 0.492 +- 0.003, simulated 0.530 +- 0.004 (triangle trimers at 85 kPa); ...".
[[nodiscard]] PreparationCheck check_preparation(const Dataset& dataset, const std::vector<ExperimentComparison>& experiments,
                                                 double z_threshold = 3.0);

/// How much a model's simulated initial packing fraction moved against another's (e.g. a
/// candidate effect against the base model), per experiment: shift = mean_b - mean_a with
/// se = sqrt(sd_a^2/K_a + sd_b^2/K_b), z = shift / se; for the diagnosis's "the winning
/// effects also change phi".
struct PackingShift {
  std::string id;
  double shift = 0.0;
  double se = 0.0;
  double z = 0.0;
};
[[nodiscard]] std::vector<PackingShift> packing_shift(const DatasetComparison& a, const DatasetComparison& b);

/// Sums per-experiment misfits into a dataset misfit (bins not copied).
[[nodiscard]] Misfit combine_misfits(const std::vector<ExperimentComparison>& experiments);

/// The misfit of one experiment alone, its seed covariance from its own replicates (what
/// compare_experiment puts in .misfit).
[[nodiscard]] Misfit experiment_misfit(const Experiment& experiment, const SimulatedBand& band,
                                       const MisfitOptions& options = {});
/// The misfits of every experiment, with the seed covariance pooled across experiments
/// (options.pool_across_experiments); what compare_dataset puts in each experiment's .misfit.
[[nodiscard]] std::vector<Misfit> dataset_misfits(const Dataset& dataset, const std::vector<SimulatedBand>& bands,
                                                  const MisfitOptions& options = {},
                                                  const NoiseModel* reference_noise = nullptr, NoiseModel* used = nullptr);

/// The misfit's features of one experiment before any noise model is applied: every
/// replicate's bin means (K x m), the measured bin means, and the scale each feature's
/// seed scatter is pooled relative to (stress: hypot(the bin's simulated mean deviator,
/// pooling_scale_floor x the experiment's RMS deviator); volumetric strain: the experiment's
/// RMS volumetric strain). `keys` name the observable and bin of each feature, as in
/// ExperimentNoise::keys. The staged diagnosis learns effects' responses on these.
struct FeatureSamples {
  std::vector<std::string> keys;
  Eigen::MatrixXd samples;
  Eigen::VectorXd measured;
  Eigen::VectorXd scale;
  [[nodiscard]] Eigen::VectorXd mean() const { return samples.colwise().mean().transpose(); }
};
[[nodiscard]] FeatureSamples feature_samples(const Experiment& experiment, const SimulatedBand& band,
                                             const MisfitOptions& options = {});

/// The misfit covariance of one experiment's features under a noise model:
/// Sigma = (1/K + c) S + diag(measurement variance + floor), K = noise.n_replicates (the
/// replicates the simulated mean averages), c = measured_sample_variance_factor.
[[nodiscard]] Eigen::MatrixXd misfit_covariance(const ExperimentNoise& noise, const MisfitOptions& options);

[[nodiscard]] nlohmann::json to_json(const WindowMetrics& w);
[[nodiscard]] nlohmann::json to_json(const ScalarComparison& s);
[[nodiscard]] nlohmann::json to_json(const Misfit& m);
[[nodiscard]] nlohmann::json to_json(const PackingComparison& p);
[[nodiscard]] nlohmann::json to_json(const CycleComparison& c);
[[nodiscard]] nlohmann::json to_json(const PreparationCheck& c);
/// Keys include id, stress_rmse_rel, modulus_rel_error, peak_rel_error, volumetric_rmse,
/// windows, misfit (issue 6's comparison.json per experiment).
[[nodiscard]] nlohmann::json to_json(const ExperimentComparison& c);
/// {"stress_rmse_rel", "chi2", "n_bins", "p_value", ..., "experiments": [...]}
[[nodiscard]] nlohmann::json to_json(const DatasetComparison& c);

}  // namespace granevo::calibration
