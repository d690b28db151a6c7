#pragma once
/// granevo's DEM fitness: a drained triaxial test of a packing of one particle shape, run by
/// LIGGGHTS in-process (or in a worker process that a bad deck cannot take down), and the
/// Young's modulus near zero strain averaged over replicate packings.
///   auto r = run_triaxial(Particle::from_shape("tri"), TriaxialProtocol{}, 7, {.run_dir = "out"});
///   if (r.ok()) std::cout << r.youngs_modulus_Pa << '\n';
///   auto m = evaluate_modulus(particle, protocol, replicate_seeds(1, 8), {.run_dir = "out"});
#include <cstdint>
#include <filesystem>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "granevo/dem/analysis.hpp"
#include "granevo/dem/particle.hpp"
#include "granevo/dem/protocol.hpp"

namespace granevo::dem {

/// CPU and wall time of one stage of a test (core-seconds: CPU time of the process).
struct StageCost {
  std::string name;  ///< insert, grow, consolidate, shear, output
  double core_seconds = 0.0;
  double wall_seconds = 0.0;
  long long steps = 0;
};

struct TriaxialResult {
  static constexpr double kUnset = std::numeric_limits<double>::quiet_NaN();
  std::string status = "failed";  ///< "ok" or "failed"
  std::string message;            ///< why it failed (LIGGGHTS' error text when it was LIGGGHTS)
  std::string run_dir;
  std::string log_path;
  std::uint64_t seed = 0;
  int packing_attempts = 0;                 ///< packings generated (1 = the first one was clean)
  long long settle_steps = 0;               ///< steps the sample settled at the grains' friction before compression
  std::vector<std::string> rejected_packings;  ///< why each rejected packing was rejected

  StressStrainCurve curve;
  Moduli moduli;
  CurveFigures figures;
  std::string estimator;                  ///< the protocol's default estimator
  double youngs_modulus_Pa = kUnset;         ///< by that estimator
  double secant_0_25_Pa = kUnset;            ///< secant modulus at 0.25 % strain
  double secant_0_5_Pa = kUnset;             ///< at 0.5 %

  // The consolidated state, at the start of the compression.
  double confining_pressure_measured_Pa = kUnset;   ///< lateral stress at the end of consolidation
  double axial_stress_consolidated_Pa = kUnset;
  double consolidation_stress_error = kUnset;       ///< max |stress / target - 1| over walls and platens
  double packing_fraction = kUnset;
  double sample_height_m = kUnset;
  double sample_diameter_m = kUnset;                ///< 2 x mean apothem of the plate polygon
  double max_overlap_ratio = kUnset;                ///< largest grain-grain overlap / R after packing
  double servo_gain_scale = 1.0;                    ///< < 1 where consolidation had to lower the servo gain
  int oscillating_walls = 0;                        ///< times consolidation halved one wall's gain (its force alternated about the target)
  double kinetic_energy_J = kUnset;                 ///< at the start of the compression
  double rms_speed_m_per_s = kUnset;                ///< sqrt(2 KE / M) then
  double mean_shear_kinetic_energy_J = kUnset;
  double inertial_number = 0.0;                  ///< (base platen speed / H0) x d x sqrt(rho / p)
  double platen_speed_m_per_s = kUnset;          ///< the base platen speed (loading.rate_rule)
  int clumps = 0;
  int spheres = 0;
  double timestep_s = 0.0;

  std::vector<StageCost> stages;
  /// CPU time of the evaluation. Isolated: the worker's CPU for this job, its process start,
  /// library load and MPI start-up included when this job started the worker.
  double core_seconds = 0.0;
  /// Wall time of the evaluation as the caller sees it (isolated: worker start, job and
  /// result transfer included).
  double wall_seconds = 0.0;
  double worker_start_core_seconds = 0.0;  ///< the part of core_seconds that started the worker (0 when reused)
  bool worker_reused = false;              ///< isolated: ran in a worker that had run jobs before
  int worker_run = 0;                      ///< isolated: this job's number in its worker (1 = it started it)
  double run_wall_seconds = 0.0;   ///< wall time inside LIGGGHTS' run commands (set-ups included)
  double run_core_seconds = 0.0;   ///< CPU time inside them: core_seconds - this is granevo's own work
  long long steps = 0;

  [[nodiscard]] bool ok() const { return status == "ok"; }
  [[nodiscard]] nlohmann::json to_json(bool with_curve = true) const;
  [[nodiscard]] static TriaxialResult from_json(const nlohmann::json& j);
};

/// Where the test stands, for progress displays.
struct Progress {
  std::string stage;        ///< insert, grow, consolidate, shear, finish
  double strain = 0.0;      ///< axial strain reached (shear)
  double fraction = 0.0;    ///< of the stage, 0-1 (approximate for consolidation)
  std::string detail;
};

struct RunOptions {
  std::filesystem::path run_dir;  ///< created; receives deck, log, stress_strain.csv, result.json, packing.vtk
  bool isolated = true;           ///< run LIGGGHTS in a worker process (survives any deck error)
  double timeout_s = 0.0;         ///< per evaluation, wall clock; 0: none
  std::function<void(const Progress&)> on_progress;
  /// In-process only: the MPI_Comm (pointer to) to open LIGGGHTS on; nullptr = MPI_COMM_SELF.
  const void* communicator = nullptr;
  /// The worker executable; empty: $GRANEVO_DEM_WORKER, next to the running program, the
  /// install location, or the build tree.
  std::filesystem::path worker;
  /// Isolated only. true: run in the calling thread's long-lived worker (started on first
  /// use, replaced when it dies or times out, recycled after worker_max_runs jobs or above
  /// worker_max_resident_bytes); false: start one worker process per evaluation.
  bool reuse_worker = true;
  int worker_max_runs = 50;
  double worker_max_resident_bytes = 1e9;
};

/// Runs one triaxial test (packing seed `seed`). Invalid input that can be seen before
/// LIGGGHTS starts throws InputError; everything that goes wrong in the engine comes back
/// as status "failed" with a message (in-process mode: LIGGGHTS itself still ends the process
/// on a deck error, so use isolated mode for decks you don't trust).
/// Writes RUN_DIR/deck, log, stress_strain.csv, result.json, packing.vtk.
[[nodiscard]] TriaxialResult run_triaxial(const Particle& particle, const TriaxialProtocol& protocol,
                                          std::uint64_t seed, const RunOptions& options);

/// Checks that can be made before LIGGGHTS runs (particle, protocol, cell size, reachable
/// confining stress, servo speed limit); throws InputError naming the problem.
void check_triaxial_input(const Particle& particle, const TriaxialProtocol& protocol);

/// The deck template to use: protocol.deck.template_path if set, else the built-in one.
/// Returns (text, name for messages).
[[nodiscard]] std::pair<std::string, std::string> load_template(const TriaxialProtocol& protocol);

/// `count` seeds derived from `base` (the same list for the same base: common random numbers).
[[nodiscard]] std::vector<std::uint64_t> replicate_seeds(std::uint64_t base, int count);

struct ReplicateOptions {
  RunOptions run;   ///< run_dir is the parent folder: one sub-folder seed_<seed> per replicate
  /// true: every candidate uses exactly the given seeds (common random numbers, so differences
  /// between candidates carry less noise); false: each seed is mixed with a hash of the shape.
  bool common_random_numbers = true;
};

/// The modulus of a shape averaged over replicate packings.
struct ModulusEstimate {
  std::string status = "failed";   ///< "ok" if at least one replicate succeeded
  std::string message;
  double mean_Pa = 0.0;
  double stderr_Pa = 0.0;          ///< standard error of the mean (NaN with one replicate)
  double stddev_Pa = 0.0;
  std::vector<std::uint64_t> seeds;
  std::vector<double> values_Pa;   ///< per seed (NaN for a failed replicate)
  std::vector<TriaxialResult> runs;
  int failures = 0;
  double core_seconds = 0.0;
  [[nodiscard]] bool ok() const { return status == "ok"; }
  [[nodiscard]] nlohmann::json to_json(bool with_curves = false) const;
};

[[nodiscard]] ModulusEstimate evaluate_modulus(const Particle& particle, const TriaxialProtocol& protocol,
                                               const std::vector<std::uint64_t>& seeds,
                                               const ReplicateOptions& options);

/// Writes the curve as CSV: axial_strain, axial_stress_Pa, lateral_stress_Pa,
/// volumetric_strain, packing_fraction, phase, cycle.
void write_curve_csv(const StressStrainCurve& curve, const std::filesystem::path& path);

}  // namespace granevo::dem
