#pragma once
/// Where a long command stands, for a live progress line: the caller names the stage and the
/// candidate and says how many runs it plans; the run service counts the runs that end, their
/// core time and failures, and estimates the time left from the throughput so far.
///   service.progress().set_stage("screening", 96);
///   service.progress().set_candidate("friction");
///   std::cerr << service.progress().snapshot().line();
///   // screening | friction | runs 37/96 | 0.21 core-h | ETA 6.5 min
#include <chrono>
#include <functional>
#include <mutex>
#include <string>

namespace granevo::runs {

class RunProgress {
public:
  struct Snapshot {
    std::string stage;
    std::string candidate;
    long stage_done = 0;      ///< runs ended since set_stage
    long stage_planned = 0;   ///< 0: not given
    long done = 0;            ///< runs ended (run now, resumed or repeated) since the start
    long planned = 0;         ///< runs planned in all (set_total), else the runs submitted so far
    long executed = 0;        ///< of `done`, run by the engine in this session
    long resumed = 0;         ///< of `done`, taken from the ledger of an earlier session
    long failed = 0;
    double core_seconds = 0.0;   ///< engine time spent in this session
    double elapsed_s = 0.0;
    double eta_s = -1.0;         ///< < 0: unknown
    /// "screening | friction | runs 37/96 | 0.21 core-h | ETA 6.5 min" (parts not set are left out).
    [[nodiscard]] std::string line() const;
  };

  RunProgress();
  /// A new stage with the runs it plans (0: unknown; then the stage's runs submitted so far).
  void set_stage(std::string stage, long planned_runs = 0);
  void set_candidate(std::string candidate);
  /// The runs the whole command plans (0: the runs submitted so far).
  void set_total(long planned_runs);
  /// Called after every change (from the run service's thread).
  void set_on_update(std::function<void(const Snapshot&)> on_update);
  [[nodiscard]] Snapshot snapshot() const;

  // Called by the run service.
  void submitted(long runs);
  enum class Source { Executed, Resumed, Repeated };
  void ended(Source source, bool ok, double core_seconds);

private:
  void notify();
  mutable std::mutex mutex_;
  Snapshot s_;
  long submitted_ = 0, stage_submitted_ = 0, total_ = 0;
  std::chrono::steady_clock::time_point start_;
  double executed_elapsed_s_ = 0.0;  ///< elapsed time at the last executed run
  std::function<void(const Snapshot&)> on_update_;
};

}  // namespace granevo::runs
