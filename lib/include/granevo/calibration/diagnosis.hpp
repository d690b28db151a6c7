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
#include "granevo/calibration/response.hpp"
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

/// How a diagnosis spends its runs (docs/calibration.md, "The staged diagnosis").
/// exhaustive: every candidate is calibrated with the minimiser (calibration.budget
/// evaluations on the fit seeds) and judged on the held-out seeds (issue 6's diagnosis).
/// staged: every candidate is screened on a cheap design, a response model predicts what its
/// best parameters could gain at most, and only candidates that could still decide the
/// verdict are fitted on the full design and judged on the held-out seeds; pairs follow
/// when no single effect explains the data.
enum class DiagnosisStrategy { Staged, Exhaustive };
[[nodiscard]] std::string to_string(DiagnosisStrategy s);
[[nodiscard]] DiagnosisStrategy parse_strategy(const std::string& name, const std::string& where = "strategy");

/// The cheap design on which every candidate is screened.
struct ScreeningDesign {
  /// Packings of this fraction of each experiment's particle count ...
  double particle_fraction = 1.0 / 3.0;
  /// ... but at least this many (and as many as the simulator accepts for the shape).
  int min_particles = 64;
  /// Seeds per screening evaluation (common to the screening base and every candidate).
  int seeds = 2;
  /// Per particle shape, screen only the experiments at the lowest, a middle and the highest
  /// confining pressure; the response of the others is interpolated in log pressure.
  bool pressure_subset = true;
  /// Parameter values per parameter (besides the off value): the two ends of the range
  /// (off inside the range) or the middle and the far end (off at one end). 1: the far end.
  int points = 2;
  void validate() const;
};

struct StagedOptions {
  ScreeningDesign screening;
  ResponseOptions response;
  /// Full-design evaluations on the fit seeds per refined candidate: the first at the
  /// screening's predicted best, each next one at the prediction corrected by the ones before
  /// (one parameter: every evaluation a node of the response; it stops when the corrected
  /// optimum moves by less than 0.03 of the range, unless the corrected response expects a
  /// gain). 3: on a curved response screened only at its end, three nodes bring the optimum
  /// within 0.03 of the range of the truth (test_response.cpp; docs/calibration.md, 7b).
  int refinements = 3;
  /// Refined candidates at most (0: as many as can still change the verdict).
  int max_refined = 0;
  /// When no single effect explains the data: the best effect plus each other one.
  bool forward = true;
  int max_pairs = 2;  ///< pairs refined at most
  void validate() const;
};

/// A stage of a diagnosis: what it ran and cost.
struct StageRecord {
  std::string name;       ///< base, base_held_out, screening_base, screening, refine, validate, pairs
  int evaluations = 0;    ///< model evaluations (each = experiments x seeds engine runs)
  int runs = 0;           ///< engine runs asked for (cache hits included)
  double core_seconds = 0.0;
};

/// Where a running diagnosis stands (progress lines).
struct DiagnosisProgress {
  std::string stage;
  std::string candidate;   ///< "" when not about one candidate
  int runs_done = 0;       ///< engine runs asked for so far (cache hits included)
  double core_seconds = 0.0;
};

/// Staged: what the rest of a diagnosis is expected to cost once the screening has ended, and
/// its bounds are known (the plan before the first run can only assume a number of refined
/// candidates). The refinement is forecast by running the refinement's own stopping rule on
/// the screening's predictions: candidates in the order of their bound, each predicted to
/// gain what its response model predicts at its best (not its optimistic bound), until no
/// bound can reach what the verdict would then need. Expected evaluations: 2 per
/// one-parameter candidate (the mean of 37 in 11 recorded diagnoses was 2.1 of at most 3), 1
/// otherwise, and one held-out evaluation each; one pair when no single candidate is
/// predicted to resolve. Totals include what was spent before.
struct DiagnosisForecast {
  bool made = false;
  int runs = 0;                ///< expected engine runs of the whole diagnosis
  double core_seconds = 0.0;   ///< expected core-seconds of the whole diagnosis
  int runs_done = 0;           ///< at the forecast (base and screening)
  double core_seconds_done = 0.0;
  std::vector<std::string> refined;  ///< the candidates expected to be refined, in order
  bool pairs = false;                ///< a pair expected (no single candidate predicted to resolve)
  /// Measured / predicted core time of the runs so far, applied to the rest (1 without a
  /// cost model: the rest is then costed at the base model's measured cost per run).
  double cost_correction = 1.0;
};
[[nodiscard]] nlohmann::json to_json(const DiagnosisForecast& f);

/// One candidate's screening: its predicted best, what it could gain at most, and whether
/// it went on to the full design.
struct ScreeningSummary {
  std::string effect;               ///< "a" or "a+b"
  bool usable = false;              ///< some screening evaluation succeeded
  std::string message;
  std::vector<double> x;            ///< predicted best, normalised
  std::vector<double> values;       ///< the same in user units
  double predicted_gain = 0.0;      ///< in chi2 on the fit seeds
  double gain_sd = 0.0;
  double optimistic_gain = 0.0;
  double decorrelation = 1.0;
  /// One-parameter effects: the predicted gain (and its sd) at 11 evenly spaced normalised
  /// values of the parameter, 0 to 1: how the misfit responds along it.
  std::vector<double> profile_x, profile_gain, profile_sd;
  double charge = 0.0;              ///< the criterion's charge for its parameters
  bool refined = false;
  std::string reason;               ///< why it was refined or stopped
  int runs = 0;
  double core_seconds = 0.0;        ///< its screening runs
};

/// Predicted core-seconds of one engine run of `experiment` (at its particle count) under
/// `model`: the caller binds the run service's cost model.
using RunCostModel = std::function<double(const Experiment& experiment, const ModelSpec& model)>;

struct DiagnosisOptions {
  DiagnosisStrategy strategy = DiagnosisStrategy::Staged;
  StagedOptions staged;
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
  /// Called after every model evaluation.
  std::function<void(const DiagnosisProgress&)> on_progress;
  /// Staged: called before each batch of evaluations with its stage, the candidates it
  /// evaluates (joined with ", ") and the engine runs it asks for (the progress line's stage).
  std::function<void(const std::string& stage, const std::string& candidates, long runs)> on_stage;
  /// Staged: predicted core-seconds of one engine run (the plan's cost model), for the
  /// forecast after screening; unset: the base model's measured cost per run.
  RunCostModel run_cost;
  /// Staged: called once the screening has ended, with the forecast of the whole diagnosis.
  std::function<void(const DiagnosisForecast&)> on_forecast;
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
  std::vector<CalibrationResult> calibrations;  ///< in candidate order (then the pairs, staged)
  Selection selection;
  double core_seconds = 0.0;
  DiagnosisStrategy strategy = DiagnosisStrategy::Staged;
  /// Staged: the screening design actually used, every candidate's (and pair's) screening,
  /// and what each stage ran.
  nlohmann::json screening_design = nlohmann::json::object();
  std::vector<ScreeningSummary> screening;
  std::vector<StageRecord> stages;
  DiagnosisForecast forecast;  ///< staged, after screening (made = false otherwise)
  int runs = 0;  ///< engine runs asked for (cache hits included)
};

/// For each candidate effect (not already in `base`): calibrate it on top of base with the
/// same seeds (exhaustive: every candidate with the minimiser; staged: screened first, only
/// those that can still decide the verdict fitted, the minimiser unused), then rank and
/// decide. A candidate already in base, or whose calibration throws, is a failed entry,
/// never the end of the diagnosis.
[[nodiscard]] Diagnosis diagnose(ExperimentSimulator& simulator, const Dataset& dataset, const ModelSpec& base,
                                 const std::vector<EffectDescription>& candidates, const Minimiser& minimiser,
                                 const DiagnosisOptions& options = {});


/// One stage of a diagnosis before it runs: fixed stages exactly, adaptive ones (refinement,
/// validation, pairs) as expected and at most.
struct PlannedStage {
  std::string name;
  std::string note;
  int runs = 0;
  int runs_max = 0;
  int cached_runs = 0;            ///< of the expected runs, those another stage already ran
  double core_seconds = 0.0;
  double core_seconds_max = 0.0;
  double wall_seconds = 0.0;      ///< at the plan's concurrency (batches of one evaluation's runs)
  double wall_seconds_max = 0.0;
};

struct DiagnosisPlan {
  DiagnosisStrategy strategy = DiagnosisStrategy::Staged;
  int concurrency = 1;
  std::vector<PlannedStage> stages;
  int runs = 0, runs_max = 0;
  double core_seconds = 0.0, core_seconds_max = 0.0;
  double wall_seconds = 0.0, wall_seconds_max = 0.0;
  /// The largest single costs (what to shrink first): label and expected core-seconds.
  std::vector<std::pair<std::string, double>> largest;
  nlohmann::json screening_design = nlohmann::json::object();
};

/// The runs `diagnose` will ask for with these inputs, and what they cost by `cost` at
/// `concurrency` simultaneous runs. The staged plan expects two refined candidates (and one
/// pair when no single effect is likely to explain the data); its maxima assume every
/// candidate is refined.
[[nodiscard]] DiagnosisPlan plan_diagnosis(ExperimentSimulator& simulator, const Dataset& dataset, const ModelSpec& base,
                                           const std::vector<EffectDescription>& candidates,
                                           const DiagnosisOptions& options, const RunCostModel& cost, int concurrency);
/// {"strategy", "runs", "runs_max", "core_hours", "core_hours_max", "wall_hours", "wall_hours_max",
///  "concurrency", "stages": [{name, runs, runs_max, core_hours, ...}], "largest": [...]}
[[nodiscard]] nlohmann::json to_json(const DiagnosisPlan& plan);
/// The plan as lines for a terminal.
[[nodiscard]] std::string plan_text(const DiagnosisPlan& plan);

[[nodiscard]] nlohmann::json to_json(const CalibrationStep& step);
[[nodiscard]] nlohmann::json to_json(const CalibrationResult& result);
/// diagnosis.json: {"status", "message", "ranking": [...], "verdict": {...}, "criterion",
/// "baseline", "failures": {...}, "calibrations": [...], "core_seconds"}
[[nodiscard]] nlohmann::json to_json(const Diagnosis& diagnosis);

}  // namespace granevo::calibration
