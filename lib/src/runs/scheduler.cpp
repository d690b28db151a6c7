#include "granevo/runs/scheduler.hpp"

#include <chrono>
#include <condition_variable>
#include <deque>
#include <exception>
#include <mutex>
#include <thread>

namespace granevo::runs {

using nlohmann::json;

json to_json(const Job& j) {
  json out = {{"id", j.id}, {"label", j.label}, {"spec", j.spec}, {"batch", j.batch}};
  if (j.predicted_core_seconds > 0) out["predicted_core_seconds"] = j.predicted_core_seconds;
  return out;
}

Job job_from_json(const json& j) {
  Job out;
  out.id = j.at("id").get<std::string>();
  out.label = j.value("label", "");
  out.spec = j.value("spec", json::object());
  out.batch = j.value("batch", 0);
  out.predicted_core_seconds = j.value("predicted_core_seconds", 0.0);
  return out;
}

json to_json(const JobResult& r) {
  return {{"id", r.id},         {"ok", r.ok},
          {"message", r.message}, {"value", r.value},
          {"core_seconds", r.core_seconds}, {"wall_seconds", r.wall_seconds},
          {"worker", r.worker}};
}

JobResult job_result_from_json(const json& j) {
  JobResult r;
  r.id = j.at("id").get<std::string>();
  r.ok = j.at("ok").get<bool>();
  r.message = j.value("message", "");
  r.value = j.contains("value") ? j.at("value") : json();
  r.core_seconds = j.value("core_seconds", 0.0);
  r.wall_seconds = j.value("wall_seconds", 0.0);
  r.worker = j.value("worker", 0);
  return r;
}

JobResult execute_safely(const Executor& executor, const Job& job) {
  const auto start = std::chrono::steady_clock::now();
  JobResult r;
  try {
    r = executor.execute(job);
  } catch (const std::exception& e) {
    r = JobResult{};
    r.ok = false;
    r.message = std::string("the run threw: ") + e.what();
    r.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  } catch (...) {
    r = JobResult{};
    r.ok = false;
    r.message = "the run threw a non-standard exception";
  }
  r.id = job.id;
  return r;
}

void SerialScheduler::run(const std::vector<Job>& jobs, const Executor& executor, const OnDone& on_done) {
  for (std::size_t i = 0; i < jobs.size(); ++i) on_done(i, execute_safely(executor, jobs[i]));
}

// The pool's threads live as long as the scheduler: a batch is published under the mutex, each
// thread takes the next index, and finished results queue up for the calling thread, which is
// the only one that calls on_done.
struct ThreadScheduler::Pool {
  std::mutex mutex;
  std::condition_variable work, finished;
  const std::vector<Job>* jobs = nullptr;
  const Executor* executor = nullptr;
  std::size_t next = 0;
  int active = 0;
  bool stop = false;
  bool abort = false;
  std::deque<std::pair<std::size_t, JobResult>> done;
  std::vector<std::thread> threads;

  void loop(int index) {
    std::unique_lock<std::mutex> lock(mutex);
    while (true) {
      work.wait(lock, [&] { return stop || (jobs && !abort && next < jobs->size()); });
      if (stop) return;
      const std::size_t i = next++;
      const Job& job = (*jobs)[i];
      const Executor& e = *executor;
      ++active;
      lock.unlock();
      JobResult r = execute_safely(e, job);
      r.worker = index;
      lock.lock();
      --active;
      done.emplace_back(i, std::move(r));
      finished.notify_one();
    }
  }
};

ThreadScheduler::ThreadScheduler(int threads) : threads_(threads < 1 ? 1 : threads) {
  if (threads_ > 1) {
    pool_ = std::make_unique<Pool>();
    for (int t = 0; t < threads_; ++t) pool_->threads.emplace_back([this, t] { pool_->loop(t); });
  }
}

ThreadScheduler::~ThreadScheduler() {
  if (!pool_) return;
  {
    std::lock_guard<std::mutex> lock(pool_->mutex);
    pool_->stop = true;
  }
  pool_->work.notify_all();
  for (auto& t : pool_->threads) t.join();
}

std::string ThreadScheduler::name() const { return threads_ == 1 ? "serial" : std::to_string(threads_) + " threads"; }

void ThreadScheduler::run(const std::vector<Job>& jobs, const Executor& executor, const OnDone& on_done) {
  if (!pool_) {
    SerialScheduler().run(jobs, executor, on_done);
    return;
  }
  if (jobs.empty()) return;
  Pool& p = *pool_;
  std::unique_lock<std::mutex> lock(p.mutex);
  p.jobs = &jobs;
  p.executor = &executor;
  p.next = 0;
  p.abort = false;
  p.done.clear();
  p.work.notify_all();
  std::size_t delivered = 0;
  std::exception_ptr error;
  while (true) {
    p.finished.wait(lock, [&] { return !p.done.empty() || (p.active == 0 && (p.abort || p.next >= jobs.size())); });
    if (p.done.empty()) break;  // nothing running, nothing left (or aborted)
    auto [index, result] = std::move(p.done.front());
    p.done.pop_front();
    lock.unlock();
    if (!error) {
      try {
        on_done(index, std::move(result));
      } catch (...) {
        error = std::current_exception();
      }
    }
    lock.lock();
    ++delivered;
    if (error) p.abort = true;
    if (delivered == jobs.size()) break;
  }
  p.jobs = nullptr;
  p.executor = nullptr;
  lock.unlock();
  if (error) std::rethrow_exception(error);
}

std::vector<JobResult> run_in_order(Scheduler& scheduler, const std::vector<Job>& jobs, const Executor& executor) {
  std::vector<JobResult> out(jobs.size());
  scheduler.run(jobs, executor, [&](std::size_t i, JobResult r) { out[i] = std::move(r); });
  return out;
}

}  // namespace granevo::runs
