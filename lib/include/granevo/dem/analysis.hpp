#pragma once
/// Stress-strain analysis of a triaxial test: the moduli "near zero strain" by several
/// estimators, peak strength and quality figures. Pure computation on a sampled curve.
///   StressStrainCurve c = ...;                 // engineering strain, compression positive
///   Moduli m = analyse_moduli(c, settings);    // m.initial_slope_Pa, m.secants, m.hyperbolic...
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "granevo/dem/protocol.hpp"

namespace granevo::dem {

/// Which part of the loading path a sample belongs to.
enum class LoadPhase { Loading = 0, Unloading = 1, Reloading = 2 };

/// The curve of one test: samples in time order. Strains are engineering strains
/// (compression positive) from the start of the compression; stresses are total stresses in
/// Pa (axial: platen force / initial cross-section).
struct StressStrainCurve {
  std::vector<double> axial_strain;
  std::vector<double> axial_stress_Pa;
  std::vector<double> lateral_stress_Pa;
  std::vector<double> volumetric_strain;   ///< 1 - V / V0 (compaction positive)
  std::vector<double> packing_fraction;
  std::vector<int> phase;                  ///< LoadPhase as int
  /// Unload-reload cycle of each sample: k (0-based) on the unloading and reloading branches
  /// of cycle k, and on the loading path the number of cycles completed before it (0 up to
  /// the first reversal, 1 between the first and the second cycle, ...), so (phase, cycle)
  /// names every branch. May be empty (the analysis infers it from `phase`).
  std::vector<int> cycle;
  [[nodiscard]] std::size_t size() const { return axial_strain.size(); }
  /// Throws std::invalid_argument unless all columns have the same length (`cycle` may be empty).
  void check() const;
};

/// A straight-line least-squares fit y = intercept + slope x.
struct LineFit {
  double slope = 0.0;
  double intercept = 0.0;
  double slope_stderr = 0.0;   ///< from the residuals (not the seed-to-seed scatter)
  int points = 0;
};
[[nodiscard]] LineFit fit_line(const std::vector<double>& x, const std::vector<double>& y);

/// q = eps / (a + b eps): initial tangent modulus 1/a, ultimate deviator 1/b (Duncan & Chang 1970).
struct HyperbolicFit {
  double a = 0.0;
  double b = 0.0;
  double initial_modulus_Pa = 0.0;
  double rms_residual_Pa = 0.0;
  bool converged = false;
};
/// Fits the hyperbola by Gauss-Newton (started from the linearised fit eps/q = a + b eps).
[[nodiscard]] HyperbolicFit fit_hyperbola(const std::vector<double>& strain, const std::vector<double>& deviator);

struct SecantModulus {
  double strain = 0.0;
  double modulus_Pa = 0.0;
};

/// The moduli of one unload-reload cycle. The reversal is the last loading sample before the
/// unloading branch, the turning point the unloading sample of smallest strain.
struct CycleModulus {
  static constexpr double kCycleNone = std::numeric_limits<double>::quiet_NaN();
  int cycle = 0;                         ///< 0-based, in time order
  double reversal_strain = kCycleNone;
  double reversal_stress_Pa = kCycleNone;
  double turning_strain = kCycleNone;
  double turning_stress_Pa = kCycleNone;
  double unloading_Pa = kCycleNone;  ///< least-squares slope of the unloading branch (>= 3 samples)
  double reloading_Pa = kCycleNone;  ///< least-squares slope of the reloading branch (>= 3 samples)
  double secant_Pa = kCycleNone;     ///< (reversal stress - turning stress) / (reversal strain - turning strain)
  int unloading_points = 0;
  int reloading_points = 0;
};

/// The cycle column of a curve: `curve.cycle` if it is filled, else inferred from the phases
/// (a new cycle starts at every entry into an unloading branch).
[[nodiscard]] std::vector<int> cycle_indices(const StressStrainCurve& curve);

/// Every modulus estimator on one curve. Values are NaN where the curve cannot give them
/// (e.g. no unload-reload cycle, too few points).
struct Moduli {
  static constexpr double kNone = std::numeric_limits<double>::quiet_NaN();
  double small_strain_slope_Pa = kNone;  ///< least-squares slope of axial stress over [0, small_strain_window]
  double initial_slope_Pa = kNone;   ///< least-squares slope of axial stress over [0, window]
  std::vector<SecantModulus> secants;
  double hyperbolic_Pa = kNone;      ///< initial tangent of the Duncan-Chang fit
  double hyperbolic_rms_Pa = kNone;
  double unload_reload_Pa = kNone;   ///< least-squares slope of the first cycle's unloading branch
  double reload_Pa = kNone;          ///< least-squares slope of the first cycle's reloading branch
  std::vector<CycleModulus> cycles;  ///< every unload-reload cycle, in time order
  int window_points = 0;
  int small_window_points = 0;
};

[[nodiscard]] Moduli analyse_moduli(const StressStrainCurve& curve, const AnalysisSettings& settings);

/// The value of `estimator` from `m` (Secant: the secant at settings.window_strain).
[[nodiscard]] double modulus_of(const Moduli& m, ModulusEstimator estimator, const AnalysisSettings& settings);

/// Secant modulus (sigma(strain) - sigma(0)) / strain on the first loading branch, with
/// sigma(strain) linearly interpolated; NaN if the curve does not reach `strain`.
[[nodiscard]] double secant_modulus(const StressStrainCurve& curve, double strain);

/// Least-squares slope of axial stress over [0, window] on the loading branch.
[[nodiscard]] LineFit window_slope(const StressStrainCurve& curve, double window);

struct CurveFigures {
  double peak_axial_stress_Pa = 0.0;
  double strain_at_peak = 0.0;
  double peak_deviator_Pa = 0.0;           ///< max (axial - lateral)
  double final_volumetric_strain = 0.0;
  double lateral_stress_mean_Pa = 0.0;
  double lateral_stress_max_error = 0.0;   ///< max |lateral / target - 1| over the compression
  double lateral_stress_rms_error = 0.0;
};
[[nodiscard]] CurveFigures curve_figures(const StressStrainCurve& curve, double confining_pressure_Pa);

/// Mean, sample standard deviation and standard error of the mean (NaN entries skipped).
struct Statistics {
  double mean = 0.0;
  double stddev = 0.0;
  double stderr_mean = 0.0;
  int n = 0;
};
[[nodiscard]] Statistics statistics(const std::vector<double>& values);

}  // namespace granevo::dem
