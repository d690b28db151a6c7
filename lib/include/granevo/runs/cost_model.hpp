#pragma once
/// What a triaxial run costs before it runs: steps x (this machine's cost per step of the
/// walls and servos + spheres x its cost per sphere-step), plus a fixed cost per run (worker
/// start, deck set-up, insertion). The steps of packing
/// growth and compression follow from the protocol; those of consolidation are not known in
/// advance and are modelled as a simulated time, learnt from the runs that finished (per shape
/// and confining pressure, then overall); a correction of the core time learnt the same way
/// absorbs what the machine figures miss (load, concurrent runs). The machine figures are
/// measured by a short calibration run and cached per machine (`granevo bench machine`).
///   CostModel model(machine_figures());
///   CostPrediction p = model.predict(particle, protocol);          // one run
///   CostPrediction all = model.predict(runs, /*concurrency*/ 8);  // a batch on 8 ranks
///   model.observe(particle, protocol, result);                     // after each run
#include <filesystem>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "granevo/dem/particle.hpp"
#include "granevo/dem/protocol.hpp"
#include "granevo/dem/triaxial.hpp"

namespace granevo::runs {

/// This machine's cost figures (one core).
struct MachineFigures {
  std::string host;
  std::string cpu_model;
  /// Defaults: docs/triaxial.md's 0.25-0.31 core-us per sphere-step at 600-6000 spheres.
  double microseconds_per_sphere_step = 0.25;  ///< core time per sphere per time step
  /// Core time per time step that does not grow with the spheres: the 14 mesh walls, their
  /// servos and the averaging fixes (~ the cost of 100-200 spheres).
  double microseconds_per_step = 33.0;
  double fixed_core_seconds = 0.30;            ///< per run: worker start, deck set-up, insertion
  std::string source = "default";              ///< "measured" (by measure_machine) or "default" (docs/triaxial.md)
  static constexpr int kVersion = 2;           ///< of the cached file: another version is measured again
  std::string measured_at;                     ///< UTC, ISO 8601
  double load_before = -1.0, load_after = -1.0;  ///< 1-minute load average around the measurement
  nlohmann::json details = nlohmann::json::object();  ///< the calibration runs
  [[nodiscard]] nlohmann::json to_json() const;
  [[nodiscard]] static MachineFigures from_json(const nlohmann::json& j);
};

/// "hostname" and the CPU model of /proc/cpuinfo.
[[nodiscard]] std::pair<std::string, std::string> machine_identity();
/// $XDG_CACHE_HOME/granevo (else ~/.cache/granevo) / machine-HOST-CPUHASH.json.
[[nodiscard]] std::filesystem::path machine_cache_path();
/// Runs the calibration deck (triangle trimers at two packing sizes, compressed to 1 %
/// strain; ~10 core-seconds) in `work_dir` and derives the figures: per stage (growth,
/// consolidation, compression) the cost per step against the number of spheres gives the cost
/// per step (intercept) and per sphere-step (slope); what the stages leave is the fixed part.
[[nodiscard]] MachineFigures measure_machine(const std::filesystem::path& work_dir);
/// The cached figures of this machine; if none (or `refresh`): measured now and cached when
/// `measure_if_missing`, else the defaults (source "default").
[[nodiscard]] MachineFigures machine_figures(bool measure_if_missing = false, bool refresh = false);

/// Steps of one run, by stage.
struct StepEstimate {
  double grow = 0.0;
  double consolidate = 0.0;
  double shear = 0.0;
  [[nodiscard]] double total() const { return grow + consolidate + shear; }
};

struct CostPrediction {
  double core_seconds = 0.0;
  double wall_seconds = 0.0;  ///< at the concurrency asked for (one run: its own core time)
  long runs = 0;
  [[nodiscard]] double core_hours() const { return core_seconds / 3600.0; }
  [[nodiscard]] double wall_hours() const { return wall_seconds / 3600.0; }
  [[nodiscard]] nlohmann::json to_json() const;
};

class CostModel {
public:
  explicit CostModel(MachineFigures machine = {});

  /// The steps the protocol implies (consolidation: the learnt or prior simulated time / dt).
  [[nodiscard]] StepEstimate steps(const dem::Particle& particle, const dem::TriaxialProtocol& protocol) const;
  /// One run; wall_seconds = core_seconds (it runs on one core).
  [[nodiscard]] CostPrediction predict(const dem::Particle& particle, const dem::TriaxialProtocol& protocol) const;
  /// A batch of runs handed out in order to `concurrency` ranks as they become free (the
  /// dynamic schedule of the run service): core time summed, wall time of that schedule.
  [[nodiscard]] CostPrediction predict(const std::vector<std::pair<dem::Particle, dem::TriaxialProtocol>>& runs,
                                       int concurrency) const;
  /// The wall time of runs of the given core times on `concurrency` ranks, handed out in order.
  [[nodiscard]] static double schedule_wall_seconds(const std::vector<double>& core_seconds, int concurrency);

  /// Learns from a finished run (ok or not): its steps per stage and its core time.
  void observe(const dem::Particle& particle, const dem::TriaxialProtocol& protocol, const dem::TriaxialResult& result);
  /// measured / predicted core time of the runs observed so far (1 before any).
  [[nodiscard]] double correction() const;
  [[nodiscard]] long observations() const;
  [[nodiscard]] const MachineFigures& machine() const { return machine_; }
  /// The model's state: machine figures, learnt consolidation times and correction.
  [[nodiscard]] nlohmann::json to_json() const;

  /// Simulated time of consolidation before any run of a kind was seen (0.009-0.019 s for
  /// dimers, rods and triangle trimers, 0.015-0.026 s for spheres at 40-170 kPa: docs/runs.md).
  static constexpr double kPriorConsolidationTime_s = 0.013;

private:
  [[nodiscard]] double consolidation_time(const dem::Particle& particle, const dem::TriaxialProtocol& protocol) const;
  [[nodiscard]] double raw_core_seconds(double spheres, const StepEstimate& steps) const;
  MachineFigures machine_;
  mutable std::mutex mutex_;
  struct Mean {
    double sum = 0.0;
    long n = 0;
  };
  std::map<std::string, Mean> consolidation_by_kind_;  ///< simulated seconds
  Mean consolidation_all_;
  Mean log_ratio_;  ///< log(measured / predicted-from-observed-steps)
};

}  // namespace granevo::runs
