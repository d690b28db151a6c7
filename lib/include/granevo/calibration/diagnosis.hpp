#pragma once
/// Calibration and diagnosis on top of an ExperimentSimulator: fit the parameters of one or
/// more effects added to a base model (the optimiser is injected, in the normalised space of
/// ParameterSpace, with a batch objective), and for a list of candidate effects calibrate
/// each, rank them with an information criterion and give the verdict.
///   CalibrationResult r = calibrate(sim, data, base, {lib.get("cohesion")}, minimiser, 60, eval);
///   Diagnosis d = diagnose(sim, data, base, candidates, minimiser, options);
///   io::write_json(out / "diagnosis.json", to_json(d));
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "granevo/calibration/effect.hpp"
#include "granevo/calibration/locate.hpp"
#include "granevo/calibration/selection.hpp"
#include "granevo/calibration/simulator.hpp"

namespace granevo::calibration {

/// Objective values for a batch of points x in [0, 1]^d (lower is better, +inf = failed).
using BatchObjective = std::function<std::vector<double>(const std::vector<std::vector<double>>& xs)>;

struct MinimiserResult {
  std::vector<double> best_x;
  double best_value = 0.0;
  int evaluations = 0;
  double core_seconds = 0.0;  ///< all steps (the base model's evaluation not included)
};

/// Any bounded minimiser on [0, 1]^d: called with the objective, the start point and the
/// budget (objective evaluations), it calls the objective in batches (one per generation for
/// CMA-ES) and must not spend more than the budget. The issue-6 driver binds granevo::opt's
/// CMA-ES here.
using Minimiser = std::function<MinimiserResult(const BatchObjective& objective, const std::vector<double>& x0, int budget)>;

/// For optimisers that do not respect the box (CMA-ES samples outside it): evaluates every
/// point clamped into [0, 1]^d and adds weight x |x - clamp(x)|^2, so the search is pulled
/// back instead of seeing a flat objective outside the box.
[[nodiscard]] BatchObjective with_box_penalty(BatchObjective objective, double weight);

/// One objective evaluation during a calibration.
struct CalibrationStep {
  int evaluation = 0;  ///< 1-based
  int batch = 0;       ///< 1-based objective call (a CMA-ES generation)
  std::vector<double> values;  ///< parameters in user units
  bool ok = false;
  std::string message;
  double misfit = 0.0;          ///< -2 ln L (+inf when failed)
  double stress_rmse_rel = 0.0;
  double best_misfit = 0.0;     ///< best so far
  double best_stress_rmse_rel = 0.0;
  double core_seconds = 0.0;
};

/// The objective the minimiser sees: x -> model = base + effects at space.from_normalised(x)
/// -> evaluate_model -> -2 ln L. Records every step and keeps the best evaluation.
class CalibrationObjective {
public:
  CalibrationObjective(ExperimentSimulator& simulator, const Dataset& dataset, ModelSpec base,
                       const std::vector<EffectDescription>& effects, EvaluationOptions options);

  [[nodiscard]] const ParameterSpace& space() const { return space_; }
  [[nodiscard]] ModelSpec model_at_values(const std::vector<double>& values) const;
  [[nodiscard]] std::vector<double> evaluate(const std::vector<std::vector<double>>& xs);
  [[nodiscard]] BatchObjective as_batch();
  /// Called after every evaluation (progress displays).
  void set_on_step(std::function<void(const CalibrationStep&)> on_step) { on_step_ = std::move(on_step); }

  [[nodiscard]] const std::vector<CalibrationStep>& history() const { return history_; }
  [[nodiscard]] bool has_best() const { return best_.ok; }
  [[nodiscard]] const ModelEvaluation& best_evaluation() const { return best_; }
  [[nodiscard]] const std::vector<double>& best_values() const { return best_values_; }

private:
  ExperimentSimulator& simulator_;
  const Dataset& dataset_;
  ModelSpec base_;
  ParameterSpace space_;
  EvaluationOptions options_;
  std::vector<CalibrationStep> history_;
  int batches_ = 0;
  ModelEvaluation best_;
  std::vector<double> best_values_;
  std::function<void(const CalibrationStep&)> on_step_;
};

struct CalibrationResult {
  std::vector<std::string> effects;
  std::vector<std::string> parameter_names;  ///< "effect.parameter"
  bool ok = false;
  std::string message;
  std::vector<double> best_values;  ///< user units
  ModelSpec model;                  ///< base + effects at the best values (write it for `compare`)
  ModelEvaluation before;           ///< the base model
  ModelEvaluation after;            ///< at the best values
  std::vector<CalibrationStep> history;
  int evaluations = 0;
  double core_seconds = 0.0;  ///< all steps (the base model's evaluation not included)
};

struct CalibrationOptions {
  EvaluationOptions evaluation;
  int budget = 40;  ///< objective evaluations
  /// Judge every candidate against the base model's noise model (its seed covariance), so
  /// that a candidate cannot lower its misfit by changing the noise rather than the means.
  bool noise_from_base = true;
  /// Called after every objective evaluation with the calibrated effects ("a+b") and the step
  /// (progress displays).
  std::function<void(const std::string& effects, const CalibrationStep& step)> on_step;
  void validate() const;
};

/// Calibrates the effects' parameters added to `base`. The search starts at the effects'
/// "off" values. `baseline`, if given, is the base model's evaluation with the same
/// evaluation options (saves one evaluation). A failed simulation is a step with ok = false;
/// the result is ok = false only if no step succeeded or the base model failed.
[[nodiscard]] CalibrationResult calibrate(ExperimentSimulator& simulator, const Dataset& dataset,
                                          const ModelSpec& base, const std::vector<EffectDescription>& effects,
                                          const Minimiser& minimiser, const CalibrationOptions& options,
                                          const ModelEvaluation* baseline = nullptr);

struct DiagnosisOptions {
  CalibrationOptions calibration;  ///< per candidate
  SelectionOptions selection;
  LocateOptions locate;
  /// Held-out seeds (disjoint from calibration.evaluation.seeds; empty = none). When given,
  /// every candidate is fitted on the calibration seeds and then judged, like the base
  /// model, on these: the minimum of a few noisy evaluations is biased low (an effect that
  /// changes the packing draws a new packing at every parameter value, and the best draw
  /// wins), and an out-of-sample comparison removes that bias. The ranking and the verdict
  /// use the validation evaluations.
  std::vector<std::uint64_t> validation_seeds;
  /// Called before each candidate is calibrated (index 1-based).
  std::function<void(const std::string& effect, int index, int total)> on_candidate;
  void validate() const;
};

struct Diagnosis {
  bool ok = false;
  std::string message;
  ModelEvaluation baseline;
  /// With validation seeds: the base model and each candidate's fitted model (in candidate
  /// order; failed ones ok = false) on those seeds; the selection is made on these.
  std::vector<std::uint64_t> validation_seeds;
  ModelEvaluation validation_baseline;
  std::vector<ModelEvaluation> validations;
  FailureReport failures;  ///< where the base model fails
  std::vector<CalibrationResult> calibrations;  ///< in candidate order
  Selection selection;
  double core_seconds = 0.0;
};

/// For each candidate effect (not already in `base`): calibrate it alone on top of base with
/// the same seeds, then rank and decide. A candidate already in base, or whose calibration
/// throws, is a failed entry, never the end of the diagnosis.
[[nodiscard]] Diagnosis diagnose(ExperimentSimulator& simulator, const Dataset& dataset, const ModelSpec& base,
                                 const std::vector<EffectDescription>& candidates, const Minimiser& minimiser,
                                 const DiagnosisOptions& options = {});

[[nodiscard]] nlohmann::json to_json(const CalibrationStep& step);
[[nodiscard]] nlohmann::json to_json(const CalibrationResult& result);
/// diagnosis.json: {"status", "message", "ranking": [...], "verdict": {...}, "criterion",
/// "baseline", "failures": {...}, "calibrations": [...], "core_seconds"}
[[nodiscard]] nlohmann::json to_json(const Diagnosis& diagnosis);

}  // namespace granevo::calibration
