#pragma once
/// The staged diagnosis's response model: how an effect's parameters move the misfit features
/// (strain-bin means of the deviator and the volumetric strain) of every experiment, learnt
/// from a few cheap screening evaluations (smaller packings, fewer seeds, a subset of the
/// experiments) relative to the base model run on the same seeds, carried over to the full
/// design as a *relative* change of each feature, and the chi2 it predicts there under the
/// base model's noise. Pure computation: no simulator, no files.
///   EffectResponse r(x_off, screened, points);              // one candidate effect
///   ResponseFit f = best_response(target, {{&r}});          // x, predicted gain, its sd, bound
///   if (f.optimistic_gain < needed) { /* the candidate cannot decide the verdict: stop it */ }
/// docs/calibration.md ("The staged diagnosis") derives every formula used here.
#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "granevo/calibration/comparison.hpp"

namespace granevo::calibration {

/// One experiment of the full design as the prediction needs it: the base model's simulated
/// feature means on the fit seeds, the measurement, the relative-response scale, the misfit
/// covariance (the base model's noise, which every candidate is judged with) and the
/// relative variance of one replicate's features (diag S / scale^2).
struct TargetExperiment {
  std::string id;
  std::string group;  ///< experiments with the same particle shape share a group
  double confining_pressure_Pa = 0.0;
  int n_particles = 0;
  std::vector<std::string> keys;
  Eigen::VectorXd base_mean, measured, scale, relative_variance;
  Eigen::MatrixXd sigma;
};

struct ResponseTarget {
  std::vector<TargetExperiment> experiments;
  /// chi2 of the base model (the prediction with no response).
  [[nodiscard]] double base_chi2() const;
  [[nodiscard]] int n_features() const;
};

/// One experiment of the screening design under the base model: per replicate features
/// (screening seeds), and the relative variance of one screening replicate's features.
struct ScreenedExperiment {
  std::string id;
  std::string group;
  double confining_pressure_Pa = 0.0;
  FeatureSamples base;
  std::vector<std::uint64_t> seeds;  ///< seed of each row of base.samples
  Eigen::VectorXd relative_variance;
};

/// A candidate's screening evaluation at one point x (normalised parameters in [0, 1]^d),
/// aligned with the screened experiments (same order). ok = false: the evaluation failed
/// (the point is not used).
struct ScreeningPoint {
  std::vector<double> x;
  bool ok = false;
  std::vector<FeatureSamples> experiments;
  std::vector<std::vector<std::uint64_t>> seeds;
};

struct ResponseOptions {
  /// Relative error of a carried-over response beyond its noise (size and interpolation
  /// bias): every predicted change g gets an extra variance (model_error x g)^2.
  double model_error = 0.25;
  /// Standard deviations added to a predicted gain for the optimistic bound.
  double bound_sigmas = 2.0;
  /// Grid points per parameter when the best x is searched (d = 1: this many; d = 2: this
  /// many per axis, at most 41).
  int grid = 201;
};

/// What the screening of one effect says about its parameters' effect on each feature.
/// Along each parameter axis the change g = (mean(x) - mean(off)) / scale (relative for
/// stress features; for volumetric strain, whose base value may be near zero, in units of
/// the scale the caller chose) is interpolated monotonically (piecewise cubic Hermite,
/// PCHIP, through the off value, where g = 0, and the screened values: no overshoot between
/// unevenly spaced values); several parameters add up. Between experiments of the same group
/// that were not screened, g is interpolated linearly in log confining pressure.
class EffectResponse {
public:
  EffectResponse(std::vector<double> x_off, const std::vector<ScreenedExperiment>& screened,
                 std::vector<ScreeningPoint> points, const ResponseOptions& options = {});

  [[nodiscard]] int dimension() const { return static_cast<int>(x_off_.size()); }
  [[nodiscard]] const std::vector<double>& x_off() const { return x_off_; }
  /// False when no screening point succeeded: nothing can be predicted.
  [[nodiscard]] bool usable() const;
  /// Var(delta of two runs with the same seed) / Var(two independent runs), estimated from
  /// the per-seed changes when there are >= 2 screening seeds (else 1): small when the effect
  /// leaves the packing as it was (it acts after packing), ~1 when it makes a new packing.
  [[nodiscard]] double decorrelation() const { return rho_; }

  /// Relative change of target experiment `t`'s features at x, with its variance (noise and
  /// model error), before the transfer factors. Unknown keys predict 0 with variance 1.
  struct Change {
    Eigen::VectorXd g, var;
  };
  [[nodiscard]] Change change(const TargetExperiment& t, const std::vector<double>& x) const;

  /// Transfer factors (stress, volumetric strain) that scale the screening's relative change
  /// to the full design: 1 until calibrate_transfer has seen full-design evaluations.
  [[nodiscard]] double transfer(bool stress) const { return stress ? lambda_stress_ : lambda_volumetric_; }
  /// Learns the transfer factors from full-design evaluations of this effect alone at the
  /// given points (observed[i][e] = FeatureSamples of target experiment e at points[i], on the
  /// fit seeds): weighted least squares of the observed relative change on the predicted one.
  void calibrate_transfer(const ResponseTarget& target, const std::vector<std::vector<double>>& points,
                          const std::vector<std::vector<FeatureSamples>>& observed);
  /// Adds a full-design evaluation of this effect alone at x (one parameter only) as a node
  /// of its response: for every screened experiment the full design also has (same id), the
  /// prediction at x becomes the observed change on the fit seeds, in the screening's units
  /// (divided by the transfer factors learnt so far), with that observation's noise; features
  /// the full design lacks keep the screening's interpolated value. Between x and the other
  /// nodes the PCHIP interpolation then follows the full design, so a second search of the
  /// best x corrects an interpolation bias that the transfer factors cannot (a curved response
  /// between two screened values). Returns false (nothing added) for an effect with other
  /// than one parameter, a point off its axis, or no matching experiment.
  bool add_full_design_point(const ResponseTarget& target, const std::vector<double>& x,
                             const std::vector<FeatureSamples>& observed);

private:
  struct Axis {
    std::vector<double> x;                 // sorted, the off value included
    std::vector<std::size_t> point;        // index into points_ (npos for the off value)
  };
  [[nodiscard]] Eigen::VectorXd screened_change(std::size_t s, const std::vector<double>& x, Eigen::VectorXd& var) const;

  std::vector<double> x_off_;
  std::vector<ScreenedExperiment> screened_;
  std::vector<ScreeningPoint> points_;
  std::vector<std::vector<Eigen::VectorXd>> g_;    // [point][screened experiment] relative change
  std::vector<std::vector<Eigen::VectorXd>> var_;  // its variance
  std::vector<Axis> axes_;
  double rho_ = 1.0;
  double lambda_stress_ = 1.0, lambda_volumetric_ = 1.0;
  ResponseOptions options_;
};

/// The prediction for the full design with one or more effects added (their changes add up).
struct ResponseFit {
  std::vector<std::vector<double>> x;  ///< per effect, the best normalised parameters
  double chi2 = 0.0;                   ///< predicted at x
  double gain = 0.0;                   ///< base chi2 - chi2 (> 0: better than the base)
  double gain_sd = 0.0;                ///< its standard deviation (screening noise, model error)
  /// The largest gain + bound_sigmas x sd over the whole parameter box: what the effects
  /// could gain at most, as far as the screening can tell.
  double optimistic_gain = 0.0;
  std::vector<double> experiment_chi2;  ///< per target experiment, predicted at x
};

struct ResponseTerm {
  const EffectResponse* effect = nullptr;
};

/// Searches the parameter box of the given effects (a grid: 1 or 2 effects of one parameter,
/// or coordinate search beyond) for the predicted best fit.
[[nodiscard]] ResponseFit best_response(const ResponseTarget& target, const std::vector<ResponseTerm>& terms,
                                        const ResponseOptions& options = {});

/// The predicted chi2 (and gain sd) at given x per effect.
[[nodiscard]] ResponseFit predict_response(const ResponseTarget& target, const std::vector<ResponseTerm>& terms,
                                           const std::vector<std::vector<double>>& x, const ResponseOptions& options = {});

}  // namespace granevo::calibration
