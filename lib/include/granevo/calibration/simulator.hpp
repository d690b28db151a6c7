#pragma once
/// The seam between "model versus measurement" and whatever simulates a triaxial test: an
/// ExperimentSimulator turns (experiment, model, seeds) into replicate curves. The DEM
/// module implements it with LIGGGHTS; tests implement it with an analytic test double.
/// evaluate_model runs every experiment of a dataset and compares it with the measurement.
///   ModelEvaluation ev = evaluate_model(simulator, dataset, model, {.seeds = {1, 2, 3, 4}});
///   if (ev.ok) std::cout << ev.comparison.stress_rmse_rel;
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "granevo/calibration/comparison.hpp"
#include "granevo/calibration/curve.hpp"
#include "granevo/calibration/dataset.hpp"
#include "granevo/calibration/effect.hpp"
#include "granevo/calibration/preparation.hpp"

namespace granevo::calibration {

struct ReplicateFailure {
  std::uint64_t seed = 0;
  std::string message;
};

/// A replicate whose run failed for a reason of its packing (no consolidation, interlocked
/// clumps, platen forces that disagree: not a deck or input error) and was run again with a
/// replacement engine seed (seeds::replacement). One entry per replacement tried.
struct ReplicateReplacement {
  std::string experiment;                ///< experiment id
  std::uint64_t seed = 0;                ///< the replicate, as the caller named it
  int attempt = 0;                       ///< 1 = first replacement
  std::uint64_t failed_engine_seed = 0;  ///< the engine seed whose run failed
  std::string reason;                    ///< why it failed (the engine's message)
  std::uint64_t engine_seed = 0;         ///< the replacement's engine seed
  bool ok = false;                       ///< the replacement succeeded (else it failed too)
};
[[nodiscard]] nlohmann::json to_json(const ReplicateReplacement& r);

/// The result of simulating one experiment with K seeds. replicates[i] was run with seeds[i]
/// (for a replaced replicate: with its replacement, listed in `replacements`); a seed whose
/// run failed, replacements included, is in failures instead, with the engine's message.
struct Simulation {
  std::vector<Curve> replicates;
  std::vector<std::uint64_t> seeds;
  std::vector<ReplicateFailure> failures;
  std::vector<ReplicateReplacement> replacements;
  double core_seconds = 0.0;  ///< of the runs and of any preparation probes
  /// How the packings were prepared (simulators that control the preparation set it).
  std::optional<PreparationOutcome> preparation;
};

/// One model of a batch and the seeds to simulate it with.
struct SimulationRequest {
  ModelSpec model;
  std::vector<std::uint64_t> seeds;
};

class ExperimentSimulator {
public:
  virtual ~ExperimentSimulator() = default;

  /// Simulates `experiment` (its shape, confining pressure, particle count and strain rate,
  /// compressed at least to its last measured strain) under `model` once per seed.
  /// Contract: the same (experiment, model, seed) gives the same curve (common random
  /// numbers rely on it); a failed run is reported in Simulation::failures, never thrown;
  /// InputError may be thrown for a model the simulator cannot accept (unknown effect, bad
  /// protocol key). Curves: engineering axial strain (compression positive), total axial
  /// stress in Pa, volumetric strain (compaction positive) if available.
  [[nodiscard]] virtual Simulation simulate(const Experiment& experiment, const ModelSpec& model,
                                            const std::vector<std::uint64_t>& seeds) = 0;

  /// Every experiment of a dataset; results[i] belongs to dataset.experiments[i]. Override to
  /// run experiments in parallel (worker processes, MPI); the default calls simulate in turn.
  [[nodiscard]] virtual std::vector<Simulation> simulate_all(const Dataset& dataset, const ModelSpec& model,
                                                             const std::vector<std::uint64_t>& seeds);

  /// "" when `experiment` can be simulated under `model`, else why not (e.g. a packing too
  /// small for the engine's cell). The staged diagnosis asks before it shrinks packings.
  [[nodiscard]] virtual std::string check(const Experiment& experiment, const ModelSpec& model) {
    (void)experiment, (void)model;
    return "";
  }
  /// Several models at once (a whole stage of a diagnosis: candidates x parameter values,
  /// each with its seeds): results[m][i] belongs to requests[m] and dataset.experiments[i],
  /// equal to simulate_all(dataset, requests[m].model, requests[m].seeds). Override to submit
  /// every run as one batch (the LIGGGHTS simulator does: one batch keeps every rank busy);
  /// the default calls simulate_all for each request in turn. Throws InputError if the
  /// simulator rejects one of the models (evaluate_models then evaluates each on its own).
  [[nodiscard]] virtual std::vector<std::vector<Simulation>> simulate_batch(const Dataset& dataset,
                                                                            const std::vector<SimulationRequest>& requests);

  /// simulate_batch with the same seeds for every model.
  [[nodiscard]] std::vector<std::vector<Simulation>> simulate_models(const Dataset& dataset,
                                                                     const std::vector<ModelSpec>& models,
                                                                     const std::vector<std::uint64_t>& seeds);
};

struct EvaluationOptions {
  /// The seeds every model is simulated with (the same for every candidate: common random
  /// numbers, so differences between models carry less noise than the models themselves).
  std::vector<std::uint64_t> seeds = {1, 2, 3, 4, 5, 6};
  /// Fewer successful replicates than this for any experiment fails the evaluation (the seed
  /// noise must be estimable: >= 2).
  int min_replicates = 2;
  ComparisonOptions comparison;
  /// If set, every misfit uses this noise model (a reference model's comparison.noise)
  /// instead of the one from the model's own replicates.
  std::shared_ptr<const NoiseModel> reference_noise;
  void validate() const;
};

/// A model compared with a dataset; ok = false (with a message) when a simulation failed too
/// often or could not be compared, never an exception for a failed run.
struct ModelEvaluation {
  bool ok = false;
  std::string message;
  DatasetComparison comparison;
  std::vector<SimulatedBand> bands;  ///< per experiment, for overlay plots
  /// Per experiment, the seed of each replicate in bands[i] (pairs replicates of two models
  /// run with common random numbers).
  std::vector<std::vector<std::uint64_t>> replicate_seeds;
  /// Per experiment: how its packings were prepared (unset if the simulator does not say).
  std::vector<std::optional<PreparationOutcome>> preparation;
  int failed_replicates = 0;
  std::vector<ReplicateReplacement> replacements;  ///< replicates run again with a new seed
  double core_seconds = 0.0;
};

/// Simulates every experiment with `model` and compares. Throws InputError only for invalid
/// options or a model the simulator rejects.
[[nodiscard]] ModelEvaluation evaluate_model(ExperimentSimulator& simulator, const Dataset& dataset,
                                             const ModelSpec& model, const EvaluationOptions& options);

/// One model of a batch of evaluations and its options (seeds, reference noise).
struct EvaluationRequest {
  ModelSpec model;
  EvaluationOptions options;
};

/// Evaluates several models with one simulate_batch call (every run of every model in one
/// batch), results in request order and equal to evaluate_model one by one. A model the
/// simulator rejects is a failed evaluation with the simulator's message (the others are
/// still evaluated); throws InputError only for invalid options.
[[nodiscard]] std::vector<ModelEvaluation> evaluate_models(ExperimentSimulator& simulator, const Dataset& dataset,
                                                           const std::vector<EvaluationRequest>& requests);
/// The same with one set of options for every model.
[[nodiscard]] std::vector<ModelEvaluation> evaluate_models(ExperimentSimulator& simulator, const Dataset& dataset,
                                                           const std::vector<ModelSpec>& models,
                                                           const EvaluationOptions& options);

/// The evaluation of simulations the caller already has (sims[i] of dataset.experiments[i]).
[[nodiscard]] ModelEvaluation evaluate_simulations(const Dataset& dataset, const std::vector<Simulation>& sims,
                                                   const EvaluationOptions& options);

[[nodiscard]] nlohmann::json to_json(const ModelEvaluation& evaluation);
/// [{experiment, seed, attempt, failed_engine_seed, reason, engine_seed, status}, ...]
[[nodiscard]] nlohmann::json replacements_json(const std::vector<ReplicateReplacement>& replacements);
/// "tri_p040k replicate 2: seed 123 failed (the confining stress ...); replaced by seed 456 (ok)", one per line.
[[nodiscard]] std::string replacements_text(const std::vector<ReplicateReplacement>& replacements);

}  // namespace granevo::calibration
