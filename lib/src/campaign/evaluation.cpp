#include "granevo/campaign/evaluation.hpp"

#include <chrono>
#include <cmath>
#include <ctime>

namespace granevo::campaign {

using nlohmann::json;

json to_json(const Task& t) {
  return {{"id", t.id}, {"generation", t.generation}, {"candidate", t.candidate},
          {"replicate", t.replicate}, {"x", t.x}, {"seed", t.seed}};
}

Task task_from_json(const json& j) {
  Task t;
  t.id = j.at("id").get<std::string>();
  t.generation = j.at("generation").get<int>();
  t.candidate = j.at("candidate").get<int>();
  t.replicate = j.at("replicate").get<int>();
  t.x = j.at("x").get<std::vector<double>>();
  t.seed = j.at("seed").get<std::uint64_t>();
  return t;
}

json to_json(const TaskResult& r) {
  return {{"id", r.id}, {"ok", r.ok}, {"value", r.ok ? json(r.value) : json(nullptr)},
          {"message", r.message}, {"wall_seconds", r.wall_seconds}, {"core_seconds", r.core_seconds},
          {"run_dir", r.run_dir}, {"details", r.details}};
}

TaskResult task_result_from_json(const json& j) {
  TaskResult r;
  r.id = j.at("id").get<std::string>();
  r.ok = j.at("ok").get<bool>();
  r.value = j.at("value").is_number() ? j.at("value").get<double>() : 0.0;
  r.message = j.value("message", "");
  r.wall_seconds = j.value("wall_seconds", 0.0);
  r.core_seconds = j.value("core_seconds", 0.0);
  r.run_dir = j.value("run_dir", "");
  r.details = j.value("details", json::object());
  return r;
}

TaskResult CallableFitness::evaluate(const Task& task) const {
  TaskResult r;
  r.id = task.id;
  const auto wall0 = std::chrono::steady_clock::now();
  const std::clock_t cpu0 = std::clock();
  try {
    r.value = f_(task.x, task.seed);
    r.ok = std::isfinite(r.value);
    if (!r.ok) r.message = "fitness returned a non-finite value";
  } catch (const std::exception& e) {
    r.ok = false;
    r.message = e.what();
  }
  r.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  r.core_seconds = static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC;
  return r;
}

runs::Job task_job(const Task& task) {
  runs::Job j;
  j.id = task.id;
  j.label = task.id;
  j.spec = to_json(task);
  return j;
}

runs::JobResult FitnessExecutor::execute(const runs::Job& job) const {
  const TaskResult r = fitness_.evaluate(task_from_json(job.spec));
  runs::JobResult out;
  out.id = job.id;
  out.ok = r.ok;
  out.message = r.message;
  out.core_seconds = r.core_seconds;
  out.wall_seconds = r.wall_seconds;
  out.value = to_json(r);
  return out;
}

TaskResult task_result_of(const runs::JobResult& result) {
  if (result.value.is_object() && result.value.contains("ok")) return task_result_from_json(result.value);
  TaskResult r;  // the job threw or could not be read: no TaskResult came back
  r.id = result.id;
  r.ok = false;
  r.message = result.message.empty() ? "the evaluation returned nothing" : result.message;
  r.core_seconds = result.core_seconds;
  r.wall_seconds = result.wall_seconds;
  return r;
}

void SchedulerEvaluator::evaluate(const std::vector<Task>& tasks, const Fitness& fitness,
                                  const std::function<void(const TaskResult&)>& on_result) {
  std::vector<runs::Job> jobs;
  jobs.reserve(tasks.size());
  for (const auto& t : tasks) jobs.push_back(task_job(t));
  const FitnessExecutor executor(fitness);
  scheduler_.run(jobs, executor, [&](std::size_t, runs::JobResult r) { on_result(task_result_of(r)); });
}

}  // namespace granevo::campaign
