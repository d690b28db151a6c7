#pragma once
/// granevo's run service: the one place where engine runs are scheduled, recorded and reused.
/// A batch of jobs goes to a Scheduler (serial, threads or MPI ranks); every run that ends is
/// written to the ledger DIR/runs.jsonl at once (write(2), fsync at most once a second, a
/// torn last line repaired on reopening), keyed by the run's identity (the job id: e.g. a hash
/// of protocol, particle and engine seed); a job whose id finished before - in this session
/// or in an earlier one that was killed - is not run again. Results come back in job order,
/// so a batch gives the same answer whatever the schedule. Each batch gets a number, recorded
/// with its runs (the batch structure a schedule simulation replays).
///   ThreadScheduler pool(2);
///   RunService service(pool, {.ledger = out / "runs.jsonl"});
///   std::vector<JobResult> r = service.run(jobs, executor);
#include <filesystem>
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "granevo/runs/ledger.hpp"
#include "granevo/runs/progress.hpp"
#include "granevo/runs/scheduler.hpp"

namespace granevo::runs {

struct RunServiceOptions {
  /// The ledger of finished runs (created; read back if it exists). Empty: runs are kept in
  /// memory only, for the service's lifetime.
  std::filesystem::path ledger;
  /// Reuse a finished run with the same id instead of running it again.
  bool reuse = true;
  double sync_interval_s = 1.0;
};

/// One run of a batch that ended, for progress displays and cost models.
struct RunEvent {
  std::size_t index = 0;       ///< of the job in the batch
  const Job& job;
  const JobResult& result;
  RunProgress::Source source;  ///< executed now, resumed from the ledger, or repeated in this session
  int done = 0;                ///< of this batch
  int total = 0;
};

class RunService {
public:
  explicit RunService(Scheduler& scheduler, RunServiceOptions options = {});
  RunService(const RunService&) = delete;
  RunService& operator=(const RunService&) = delete;

  /// Runs the batch and returns one result per job, in job order. A job whose id already
  /// finished is not run: the first time this session asks for a run the ledger holds from
  /// an earlier session, its recorded result comes back as it was (with its core time: the
  /// command consumed it); a run asked for again in this session comes back with core and
  /// wall time 0 (nothing was spent again). Jobs with the same id in one batch run once.
  /// `on_run`, if given, is called for every job of this batch as it ends (after the
  /// service-wide one).
  [[nodiscard]] std::vector<JobResult> run(std::vector<Job> jobs, const Executor& executor,
                                           const std::function<void(const RunEvent&)>& on_run = {});

  /// Called for every job of a batch as it ends (on the calling thread).
  void set_on_run(std::function<void(const RunEvent&)> on_run) { on_run_ = std::move(on_run); }
  [[nodiscard]] RunProgress& progress() { return progress_; }
  [[nodiscard]] Scheduler& scheduler() { return scheduler_; }
  [[nodiscard]] int concurrency() const { return scheduler_.concurrency(); }
  [[nodiscard]] const std::filesystem::path& ledger_path() const { return options_.ledger; }

  struct Counters {
    long executed = 0;         ///< runs the engine ran in this session
    long resumed = 0;          ///< runs taken from the ledger of an earlier session
    long repeats = 0;          ///< requests for a run this session already had
    long failures = 0;         ///< of executed + resumed
    double core_seconds = 0.0;          ///< of executed + resumed (what the command consumed)
    double executed_core_seconds = 0.0; ///< of executed only (what this session spent)
    int batches = 0;
  };
  [[nodiscard]] Counters counters() const;
  /// 1 for a new ledger, then one more than the last session the ledger holds (a resume).
  [[nodiscard]] int session() const { return session_; }
  /// Runs the ledger held when the service opened it.
  [[nodiscard]] std::size_t ledger_runs_at_open() const { return ledger_at_open_; }
  /// Bytes of a torn last ledger line dropped at opening.
  [[nodiscard]] std::size_t repaired_bytes() const { return ledger_ ? ledger_->repaired_bytes() : 0; }
  /// Forces the ledger to disk (fsync).
  void sync();
  /// Every run of the ledger (read at opening, appended since), e.g. to teach a cost model
  /// what an earlier session learnt. Nothing without a ledger.
  void for_each_recorded(const std::function<void(const Job& job, const JobResult& result)>& f) const;

private:
  [[nodiscard]] std::optional<JobResult> recorded(const std::string& id) const;
  void record(const Job& job, const JobResult& result, const RunProgress::Snapshot& at_submission);

  Scheduler& scheduler_;
  RunServiceOptions options_;
  std::optional<Ledger> ledger_;
  std::unordered_map<std::string, JobResult> memory_;  ///< without a ledger
  std::unordered_set<std::string> seen_;               ///< ids asked for in this session
  std::size_t ledger_at_open_ = 0;
  int session_ = 1;
  Counters counters_;
  RunProgress progress_;
  std::function<void(const RunEvent&)> on_run_;
  mutable std::recursive_mutex mutex_;  // counters() may be called from on_run
  std::chrono::steady_clock::time_point start_;
};

/// The ledger record of a run (what DIR/runs.jsonl holds a line of).
[[nodiscard]] nlohmann::json run_record(const Job& job, const JobResult& result, int session, double finished_s);

/// A 32-hex-digit identity hash of a text (the id of a run from its full identity).
[[nodiscard]] std::string identity_hash(const std::string& identity);

}  // namespace granevo::runs
