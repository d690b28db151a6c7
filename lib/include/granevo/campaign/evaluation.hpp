#pragma once
/// The unit of work of a campaign and the seam where serial or MPI evaluation plugs in
/// (pagmo's batch evaluator): the optimiser never knows how or where a fitness is computed.
/// Every evaluator runs on the run service's scheduler core (granevo/runs/scheduler.hpp).
///   SerialEvaluator serial;
///   serial.evaluate(tasks, fitness, [&](const TaskResult& r) { ledger.append(r); });
#include <cstdint>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "granevo/runs/scheduler.hpp"

namespace granevo::campaign {

/// One replicate of one candidate: evaluate the fitness at x with this seed.
struct Task {
  std::string id;          ///< unique in the campaign, e.g. "g0003-c05-r1"
  int generation = 0;
  int candidate = 0;       ///< index in the generation's ask()
  int replicate = 0;
  std::vector<double> x;   ///< the candidate in the user's parameter space (blueprint angles)
  std::uint64_t seed = 0;  ///< packing seed of this replicate
};
[[nodiscard]] nlohmann::json to_json(const Task& task);
[[nodiscard]] Task task_from_json(const nlohmann::json& j);

/// What evaluating a task gave. A failure is a status, never an exception.
struct TaskResult {
  std::string id;
  bool ok = false;
  double value = 0.0;         ///< the raw measured quantity (e.g. Young's modulus in Pa)
  std::string message;        ///< error text when !ok
  double wall_seconds = 0.0;
  double core_seconds = 0.0;
  std::string run_dir;        ///< where the evaluation's files are, if any
  nlohmann::json details = nlohmann::json::object();  ///< fitness-specific extras
};
[[nodiscard]] nlohmann::json to_json(const TaskResult& result);
[[nodiscard]] TaskResult task_result_from_json(const nlohmann::json& j);

/// A fitness evaluates one task. Implementations: geometric objectives, the DEM triaxial
/// modulus, a user's callable. evaluate() must not throw for a bad candidate: it returns a
/// failed TaskResult.
class Fitness {
public:
  virtual ~Fitness() = default;
  [[nodiscard]] virtual TaskResult evaluate(const Task& task) const = 0;
  /// A short description for reports and the ledger's header.
  [[nodiscard]] virtual nlohmann::json describe() const { return nlohmann::json::object(); }
};

/// Wraps a callable as a Fitness: f(x, seed) -> value; an exception becomes a failed result.
class CallableFitness : public Fitness {
public:
  using Function = std::function<double(const std::vector<double>& x, std::uint64_t seed)>;
  explicit CallableFitness(Function f, std::string name = "callable") : f_(std::move(f)), name_(std::move(name)) {}
  [[nodiscard]] TaskResult evaluate(const Task& task) const override;
  [[nodiscard]] nlohmann::json describe() const override { return {{"kind", name_}}; }

private:
  Function f_;
  std::string name_;
};

/// Evaluates a batch of tasks, calling on_result for each as soon as it finishes (in any
/// order, on the calling thread).
class BatchEvaluator {
public:
  virtual ~BatchEvaluator() = default;
  virtual void evaluate(const std::vector<Task>& tasks, const Fitness& fitness,
                        const std::function<void(const TaskResult&)>& on_result) = 0;
  /// How many tasks run at once (for progress estimates).
  [[nodiscard]] virtual int concurrency() const { return 1; }
  [[nodiscard]] virtual std::string name() const = 0;
};

/// A fitness as a job executor of the run service: the job's spec is the task (to_json),
/// its value the TaskResult.
class FitnessExecutor : public runs::Executor {
public:
  explicit FitnessExecutor(const Fitness& fitness) : fitness_(fitness) {}
  [[nodiscard]] runs::JobResult execute(const runs::Job& job) const override;

private:
  const Fitness& fitness_;
};
[[nodiscard]] runs::Job task_job(const Task& task);
/// The TaskResult a FitnessExecutor job gave (a failed one with the job's message if none).
[[nodiscard]] TaskResult task_result_of(const runs::JobResult& result);

/// Evaluates tasks on any scheduler of the run service (serial, threads, MPI ranks).
class SchedulerEvaluator : public BatchEvaluator {
public:
  explicit SchedulerEvaluator(runs::Scheduler& scheduler) : scheduler_(scheduler) {}
  void evaluate(const std::vector<Task>& tasks, const Fitness& fitness,
                const std::function<void(const TaskResult&)>& on_result) override;
  [[nodiscard]] int concurrency() const override { return scheduler_.concurrency(); }
  [[nodiscard]] std::string name() const override { return scheduler_.name(); }

private:
  runs::Scheduler& scheduler_;
};

/// Evaluates tasks one after another in this process.
class SerialEvaluator : public SchedulerEvaluator {
public:
  SerialEvaluator() : SchedulerEvaluator(serial_) {}

private:
  runs::SerialScheduler serial_;
};

}  // namespace granevo::campaign
