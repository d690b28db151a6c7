#pragma once
/// MPI batch evaluation of a campaign: one rank schedules, the others evaluate, tasks handed
/// out dynamically so slow evaluations don't idle the rest. It is the run service's MPI
/// scheduler (granevo/runs/mpi.hpp, the only source that sees mpi.h) under the campaign's
/// BatchEvaluator; this header is MPI-free.
///   if (mpi::launched_under_mpirun()) { mpi::Session session; if (session.rank() == 0) {
///     MpiEvaluator ev(session); run campaign with ev; ev.shutdown(); } else serve(session, fitness); }
#include <memory>

#include "granevo/campaign/evaluation.hpp"
#include "granevo/runs/mpi.hpp"

namespace granevo::campaign::mpi {

using runs::mpi::launched_under_mpirun;
using runs::mpi::Session;

/// Rank 0's evaluator: sends tasks to ranks 1..P-1 as they become free. With P = 1 it
/// evaluates in-process (like SerialEvaluator).
class MpiEvaluator : public SchedulerEvaluator {
public:
  explicit MpiEvaluator(const Session& session);
  [[nodiscard]] std::string name() const override { return "mpi"; }
  /// Tells the workers to return from serve(). Call once, at the end, on rank 0.
  void shutdown() { scheduler_->shutdown(); }

private:
  explicit MpiEvaluator(std::unique_ptr<runs::mpi::MpiScheduler> scheduler);
  std::unique_ptr<runs::mpi::MpiScheduler> scheduler_;
};

/// A worker rank's loop: receive a task, evaluate it, send the result, until rank 0 shuts
/// down. Returns the number of tasks evaluated.
long serve(const Session& session, const Fitness& fitness);

}  // namespace granevo::campaign::mpi
