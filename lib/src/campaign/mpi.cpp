// The campaign's MPI evaluator on the run service's MPI scheduler (lib/src/runs/mpi.cpp is
// the one file that includes mpi.h).
#include "granevo/campaign/mpi.hpp"

namespace granevo::campaign::mpi {

MpiEvaluator::MpiEvaluator(const Session& session)
    : MpiEvaluator(std::make_unique<runs::mpi::MpiScheduler>(session)) {}

MpiEvaluator::MpiEvaluator(std::unique_ptr<runs::mpi::MpiScheduler> scheduler)
    : SchedulerEvaluator(*scheduler), scheduler_(std::move(scheduler)) {}

long serve(const Session& session, const Fitness& fitness) {
  const FitnessExecutor executor(fitness);
  return runs::mpi::serve(session, executor);
}

}  // namespace granevo::campaign::mpi
