#pragma once
/// MPI scheduling of the run service: rank 0 hands jobs to ranks 1..P-1 as they become free
/// (dynamic scheduling: a slow run does not idle the others) and receives every result; the
/// other ranks serve jobs with their own executor (a DEM run in its own LIGGGHTS worker
/// process). The only source file of granevo's batch evaluation that sees mpi.h is
/// lib/src/runs/mpi.cpp; this header is MPI-free.
///   // a whole command: rank 0 runs it, the other ranks serve its jobs until it returns
///   return runs::mpi::run_distributed(2, executor, [&](runs::Scheduler& s) { return command(s); });
#include <functional>
#include <memory>
#include <string>

#include "granevo/runs/scheduler.hpp"

namespace granevo::runs::mpi {

/// True when this process was started by mpirun/mpiexec (Open MPI, MPICH, PMIx or Slurm
/// environment variables), i.e. MPI should be initialised.
[[nodiscard]] bool launched_under_mpirun();

/// Initialises MPI (MPI_THREAD_FUNNELED) unless already done, finalises on destruction if it
/// initialised it.
class Session {
public:
  Session();
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;
  [[nodiscard]] int rank() const { return rank_; }
  [[nodiscard]] int size() const { return size_; }
  /// Every rank waits here.
  void barrier() const;
  /// Rank 0's value of x, on every rank.
  [[nodiscard]] std::string broadcast(const std::string& x) const;

private:
  int rank_ = 0, size_ = 1;
  bool owns_ = false;
};

/// Rank 0's scheduler: sends jobs to ranks 1..P-1 as they become free and calls on_done as
/// results arrive. With P = 1 it runs the jobs itself, one after another. Waits by polling
/// with short sleeps (20 us to 2 ms), so the scheduling rank costs almost no CPU: on a
/// machine with C cores use P = C + 1.
class MpiScheduler : public Scheduler {
public:
  explicit MpiScheduler(const Session& session);
  ~MpiScheduler() override;
  void run(const std::vector<Job>& jobs, const Executor& executor, const OnDone& on_done) override;
  [[nodiscard]] int concurrency() const override;
  [[nodiscard]] std::string name() const override;
  /// Tells the serving ranks to return from serve(). Called by the destructor if not before.
  void shutdown();

private:
  const Session& session_;
  bool shut_down_ = false;
};

/// A serving rank's loop: receive a job, execute it, send the result, until rank 0 shuts
/// down. Returns the number of jobs executed.
long serve(const Session& session, const Executor& executor);

/// Runs a whole command with the right scheduler. Without mpirun: `command` on this process
/// with a ThreadScheduler of `threads` threads. Under mpirun: rank 0 runs `command` with an
/// MpiScheduler while ranks 1..P-1 serve `executor` (so a job's spec must carry everything a
/// serving rank needs); the serving ranks are released when `command` returns or throws,
/// and what it throws is rethrown on rank 0. Returns the command's value on rank 0 (or
/// without MPI), 0 on the serving ranks. The scheduler's name() says how many ranks run.
int run_distributed(int threads, const Executor& executor, const std::function<int(Scheduler&)>& command);

}  // namespace granevo::runs::mpi
