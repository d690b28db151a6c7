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

/// The result of simulating one experiment with K seeds. replicates[i] was run with seeds[i];
/// a seed whose run failed is in failures instead, with the engine's message.
struct Simulation {
  std::vector<Curve> replicates;
  std::vector<std::uint64_t> seeds;
  std::vector<ReplicateFailure> failures;
  double core_seconds = 0.0;  ///< of the runs and of any preparation probes
  /// How the packings were prepared (simulators that control the preparation set it).
  std::optional<PreparationOutcome> preparation;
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
  /// Per experiment: how its packings were prepared (unset if the simulator does not say).
  std::vector<std::optional<PreparationOutcome>> preparation;
  int failed_replicates = 0;
  double core_seconds = 0.0;
};

/// Simulates every experiment with `model` and compares. Throws InputError only for invalid
/// options or a model the simulator rejects.
[[nodiscard]] ModelEvaluation evaluate_model(ExperimentSimulator& simulator, const Dataset& dataset,
                                             const ModelSpec& model, const EvaluationOptions& options);

[[nodiscard]] nlohmann::json to_json(const ModelEvaluation& evaluation);

}  // namespace granevo::calibration
