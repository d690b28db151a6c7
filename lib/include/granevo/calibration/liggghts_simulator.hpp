#pragma once
/// The ExperimentSimulator on granevo's DEM engine: every experiment (shape, confining
/// pressure, particle count, strain rate) is run as a triaxial test by LIGGGHTS in worker
/// processes (dem::run_triaxial, isolated), with the model's protocol and its effects applied
/// (protocol changes and deck fragments, parameter values substituted). Every run goes
/// through the run service (granevo/runs/run_service.hpp): deterministic per seed, never run
/// twice (identity: protocol, particle, engine seed; with a ledger also across a kill and a
/// resume), spread over `jobs` threads or the MPI ranks of the service's scheduler, and a
/// replicate whose packing failed is replaced by the next derived seed. Built only with
/// GRANEVO_WITH_LIGGGHTS.
///   LiggghtsSimulator sim(EffectLibrary::load({builtin_effects_folder()}), {.work_dir = "out/runs"});
///   ModelEvaluation ev = evaluate_model(sim, dataset, model, {.seeds = {1, 2, 3, 4}});
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "granevo/calibration/effect.hpp"
#include "granevo/calibration/preparation.hpp"
#include "granevo/calibration/simulator.hpp"
#include "granevo/dem/analysis.hpp"
#include "granevo/dem/particle.hpp"
#include "granevo/dem/protocol.hpp"
#include "granevo/runs/cost_model.hpp"
#include "granevo/runs/run_service.hpp"

namespace granevo::calibration {

/// liggghts_templates/effects, found with io::data_path ($GRANEVO_DATA_DIR, the installed
/// share/granevo, the source tree). Throws io::IoError when it is nowhere.
[[nodiscard]] std::filesystem::path builtin_effects_folder();

/// The built-in effects plus every folder in `user_folders` (later folders may not redefine
/// a name: EffectLibrary::load reports it).
[[nodiscard]] EffectLibrary load_effect_library(const std::vector<std::filesystem::path>& user_folders = {});

/// One finished triaxial run, for progress displays.
struct RunReport {
  std::string experiment;
  std::uint64_t seed = 0;
  bool ok = false;
  bool cached = false;
  std::string message;
  double core_seconds = 0.0;
  double wall_seconds = 0.0;
  int done = 0;   ///< runs finished in the current simulate / simulate_all call
  int total = 0;  ///< runs in that call
  bool resumed = false;   ///< taken from the ledger of an earlier session (cached is true too)
  int replacement = 0;    ///< > 0: the run replaces a failed replicate (attempt number)
};

struct LiggghtsSimulatorOptions {
  /// Run folders go under work_dir / EXPERIMENT / MODEL-HASH / seed_N (created).
  std::filesystem::path work_dir;
  /// Concurrent worker processes (this machine has 2 cores).
  int jobs = 2;
  /// Keep the folders of successful runs (deck, log, curve, packing.vtk); failed runs are
  /// always kept for inspection.
  bool keep_runs = false;
  /// Wall-clock limit per run; 0 = none.
  double timeout_s = 1800.0;
  /// The compression goes this much past the experiment's last measured strain
  /// (relative), at least two samples of the protocol.
  double strain_margin = 0.02;
  /// Reuse a (protocol, particle, seed) already run (only for the simulator's own service;
  /// a shared service has its own policy).
  bool cache = true;
  /// The granevo-dem-worker executable (empty: dem's default search).
  std::filesystem::path worker;
  std::function<void(const RunReport&)> on_run;
  /// A replicate whose run failed for a packing reason (runs::FailureKind::Packing) is run
  /// again with seeds::replacement(engine seed, 1, 2, ...), at most this many times.
  int max_replacements = 2;
  /// The run service to run through: its scheduler (threads or MPI ranks) and its ledger
  /// (OUT/runs.jsonl makes a command resumable). Null: a private service with `jobs` threads
  /// and no ledger.
  std::shared_ptr<runs::RunService> service;
  /// What runs a triaxial job (null: the DEM engine, runs::TriaxialExecutor). Under MPI the
  /// serving ranks use their own executor; this one is used where the runs execute here.
  std::shared_ptr<const runs::Executor> executor;
  /// The cost model (granevo/runs/cost_model.hpp): predicts every run (the progress line's
  /// ETA, predict_cost) and learns from every run that ends. Null: a default one.
  std::shared_ptr<runs::CostModel> cost_model;
  /// Where the packing curves learnt by preparation matching are kept between runs (loaded at
  /// construction, rewritten after every search); empty: work_dir / "preparation.json".
  std::filesystem::path preparation_cache;
  void validate() const;
};

class LiggghtsSimulator final : public ExperimentSimulator {
public:
  /// `library` must hold every effect the models name (bind_protocol_defaults is applied
  /// per model). Throws InputError for invalid options.
  LiggghtsSimulator(EffectLibrary library, LiggghtsSimulatorOptions options);

  [[nodiscard]] Simulation simulate(const Experiment& experiment, const ModelSpec& model,
                                    const std::vector<std::uint64_t>& seeds) override;
  /// All experiments x seeds as one batch of the run service.
  [[nodiscard]] std::vector<Simulation> simulate_all(const Dataset& dataset, const ModelSpec& model,
                                                     const std::vector<std::uint64_t>& seeds) override;
  /// All models x experiments x seeds as one batch (then one batch per round of replacements).
  [[nodiscard]] std::vector<std::vector<Simulation>> simulate_batch(const Dataset& dataset,
                                                                    const std::vector<SimulationRequest>& requests) override;

  /// The protocol that simulates `experiment` under `model`: model.protocol, the experiment's
  /// settings (particles.count, particles.sphere_radius_m, loading.confining_pressure_Pa,
  /// loading.strain_rate_per_s, loading.final_strain, and loading.unload_reload at the
  /// measured cycle's reversal strain and amplitude), then every effect that is not off, in
  /// order; then, when the model matches the preparation (model.preparation) and prepare()
  /// has found it, packing.friction = the matched packing friction. Throws InputError naming
  /// the model key or the effect and fragment line.
  [[nodiscard]] dem::TriaxialProtocol protocol_for(const Experiment& experiment, const ModelSpec& model) const;
  /// dem::check_triaxial_input on protocol_for: "" or the reason the engine would refuse it.
  [[nodiscard]] std::string check(const Experiment& experiment, const ModelSpec& model) override;
  [[nodiscard]] static dem::Particle particle_for(const Experiment& experiment);

  /// Sample preparation (docs/calibration.md, "Sample preparation"): for every experiment
  /// whose model asks for a target packing fraction, finds the packing friction that gives it
  /// (packing-only probes on the preparation's probe seeds, all experiments' searches in one
  /// pool of `jobs` workers), reusing the packing curves of this simulator and of the cache
  /// file; a model with effects starts from its base model's friction (max_derived_probes).
  /// Returns one outcome per experiment ("fixed" where nothing is matched). simulate and
  /// simulate_all call it; an experiment whose target cannot be reached fails every
  /// replicate with the search's message (which names the reachable range).
  [[nodiscard]] std::vector<PreparationOutcome> prepare(const std::vector<const Experiment*>& experiments,
                                                        const ModelSpec& model);
  [[nodiscard]] const PreparationCache& preparation_cache() const { return prep_cache_; }

  [[nodiscard]] const EffectLibrary& library() const { return library_; }
  [[nodiscard]] const LiggghtsSimulatorOptions& options() const { return options_; }

  /// Totals since construction. A run resumed from the ledger of an earlier session counts
  /// as a run with its recorded cost (the command consumed it), so an interrupted and resumed
  /// command reports what an uninterrupted one does.
  struct Counters {
    long runs = 0;          ///< distinct engine runs (run now or resumed), probes excluded
    long cache_hits = 0;    ///< runs asked for again (no cost)
    long failures = 0;      ///< of runs
    long resumed = 0;       ///< of runs and probes, taken from the ledger of an earlier session
    long replacements = 0;  ///< replacement runs for failed replicates
    double core_seconds = 0.0;  ///< of the runs and probes (CPU time of the workers)
    long probe_runs = 0;        ///< packing-only runs of the preparation searches
    double probe_core_seconds = 0.0;
  };
  [[nodiscard]] Counters counters() const;
  [[nodiscard]] runs::RunService& service() { return *service_; }
  [[nodiscard]] runs::CostModel& cost_model() { return *cost_model_; }
  /// What simulating these requests would cost (the runs not yet finished in the service are
  /// not told apart: every run counts), at the service's concurrency: the run plan's figures.
  [[nodiscard]] runs::CostPrediction predict_cost(const Dataset& dataset, const std::vector<SimulationRequest>& requests) const;
  /// Every replicate replaced since construction (each failed run once, in the order seen).
  [[nodiscard]] std::vector<ReplicateReplacement> replacements() const;

private:
  std::vector<std::vector<Simulation>> run_batch(const std::vector<const Experiment*>& experiments,
                                                 const std::vector<SimulationRequest>& requests);
  // Sample preparation (liggghts_simulator.cpp, "Sample preparation").
  [[nodiscard]] nlohmann::json unmatched_protocol(const Experiment& experiment, const ModelSpec& model) const;
  [[nodiscard]] std::string match_key(const Experiment& experiment, const ModelSpec& model, double target) const;
  std::vector<PackingProbe> run_probes(const std::vector<std::pair<const Experiment*, nlohmann::json>>& requests,
                                       const std::vector<std::uint64_t>& probe_seeds);
  std::vector<std::vector<Simulation>> simulate_prepared(const std::vector<const Experiment*>& experiments,
                                                         const std::vector<SimulationRequest>& requests);

  EffectLibrary library_;
  LiggghtsSimulatorOptions options_;
  std::unique_ptr<runs::Scheduler> own_scheduler_;
  std::shared_ptr<runs::RunService> service_;
  std::shared_ptr<const runs::Executor> executor_;
  std::shared_ptr<runs::CostModel> cost_model_;
  mutable std::mutex mutex_;
  Counters counters_;
  std::vector<ReplicateReplacement> replacements_;
  PreparationCache prep_cache_;                     ///< packing curves by packing key
  std::map<std::string, PreparationOutcome> matched_;  ///< searches done, by match_key
};

/// A DEM curve as a calibration Curve: the loading envelope (samples of phase Loading whose
/// strain exceeds every earlier one), every unload-reload cycle (Unloading samples with
/// strictly decreasing strain after the reversal, i.e. the last envelope sample before them;
/// Reloading samples, and Loading samples still at or below the reversal strain, with strictly
/// increasing strain), and the packing fraction at the start of the compression.
[[nodiscard]] Curve simulated_curve(const dem::StressStrainCurve& curve, double initial_packing_fraction);

/// The loading branch of a DEM curve as a calibration Curve: samples of phase Loading with
/// strictly increasing strain (total axial stress, volumetric strain compaction positive).
[[nodiscard]] Curve loading_curve(const std::vector<double>& axial_strain, const std::vector<double>& axial_stress_Pa,
                                  const std::vector<double>& volumetric_strain, const std::vector<int>& phase);

}  // namespace granevo::calibration
