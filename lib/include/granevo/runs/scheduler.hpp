#pragma once
/// The scheduler core of granevo's run service: a batch of jobs (a JSON spec each) is handed
/// to an Executor, serially, on a pool of threads or over MPI ranks (runs/mpi.hpp), and every
/// result comes back to the calling thread the moment it ends, with the index of its job, so
/// the caller can record it at once and still assemble the batch in submission order
/// (deterministic whatever the completion order). Campaigns, the calibration commands and the
/// DEM replicates all run through this one core (docs/runs.md).
///   ThreadScheduler pool(2);
///   pool.run(jobs, executor, [&](std::size_t i, JobResult r) { results[i] = std::move(r); });
#include <cstddef>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace granevo::runs {

/// One unit of work. `spec` must hold everything an executor needs (under MPI it travels to
/// another process, possibly on another node).
struct Job {
  std::string id;      ///< unique within a batch (the run service uses the run's identity hash)
  std::string label;   ///< for people: "tri_p040k seed 3"
  nlohmann::json spec;
  int batch = 0;       ///< set by the run service: the call that submitted it
  double predicted_core_seconds = 0.0;  ///< from the cost model, 0 if unknown (progress / ETA)
};
[[nodiscard]] nlohmann::json to_json(const Job& job);
[[nodiscard]] Job job_from_json(const nlohmann::json& j);

/// What a job gave. A failed job is ok = false with a message, never an exception.
struct JobResult {
  std::string id;
  bool ok = false;
  std::string message;
  nlohmann::json value;        ///< the executor's output (also for a failed job, if it has one)
  double core_seconds = 0.0;   ///< CPU time the job cost (its worker processes included)
  double wall_seconds = 0.0;
  int worker = 0;              ///< thread index or MPI rank that ran it
};
[[nodiscard]] nlohmann::json to_json(const JobResult& result);
[[nodiscard]] JobResult job_result_from_json(const nlohmann::json& j);

/// Runs one job. Must be safe to call from several threads at once and must not throw (the
/// schedulers turn an exception into a failed result anyway).
class Executor {
public:
  virtual ~Executor() = default;
  [[nodiscard]] virtual JobResult execute(const Job& job) const = 0;
};

/// An executor from a callable (tests, geometric fitnesses).
class CallableExecutor : public Executor {
public:
  using Function = std::function<JobResult(const Job&)>;
  explicit CallableExecutor(Function f) : f_(std::move(f)) {}
  [[nodiscard]] JobResult execute(const Job& job) const override { return f_(job); }

private:
  Function f_;
};

/// Calls executor.execute, turning an exception into a failed result with the job's id.
[[nodiscard]] JobResult execute_safely(const Executor& executor, const Job& job);

class Scheduler {
public:
  /// Called on the thread that called run(), once per job, as each ends (in any order).
  using OnDone = std::function<void(std::size_t index, JobResult result)>;
  virtual ~Scheduler() = default;
  /// Runs every job and returns when all have ended. An exception thrown by on_done ends the
  /// batch (after the jobs already running have ended) and is rethrown.
  virtual void run(const std::vector<Job>& jobs, const Executor& executor, const OnDone& on_done) = 0;
  /// Jobs that run at once.
  [[nodiscard]] virtual int concurrency() const = 0;
  [[nodiscard]] virtual std::string name() const = 0;
};

/// One job after another on the calling thread.
class SerialScheduler : public Scheduler {
public:
  void run(const std::vector<Job>& jobs, const Executor& executor, const OnDone& on_done) override;
  [[nodiscard]] int concurrency() const override { return 1; }
  [[nodiscard]] std::string name() const override { return "serial"; }
};

/// A pool of `threads` threads kept alive between batches (so a DEM worker process bound to
/// a thread is reused from batch to batch); jobs are taken in order as threads become free.
/// With one thread, jobs run on the calling thread.
class ThreadScheduler : public Scheduler {
public:
  explicit ThreadScheduler(int threads);
  ~ThreadScheduler() override;
  ThreadScheduler(const ThreadScheduler&) = delete;
  ThreadScheduler& operator=(const ThreadScheduler&) = delete;
  void run(const std::vector<Job>& jobs, const Executor& executor, const OnDone& on_done) override;
  [[nodiscard]] int concurrency() const override { return threads_; }
  [[nodiscard]] std::string name() const override;

private:
  struct Pool;
  int threads_;
  std::unique_ptr<Pool> pool_;
};

/// Runs the batch and returns the results in job order.
[[nodiscard]] std::vector<JobResult> run_in_order(Scheduler& scheduler, const std::vector<Job>& jobs,
                                                  const Executor& executor);

}  // namespace granevo::runs
