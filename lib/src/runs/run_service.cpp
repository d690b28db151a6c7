#include "granevo/runs/run_service.hpp"

#include <cstdio>

#include "granevo/seeds.hpp"

namespace granevo::runs {

using nlohmann::json;

std::string identity_hash(const std::string& identity) {
  const std::uint64_t a = seeds::fnv1a(identity);
  const std::uint64_t b = splitmix64(seeds::fnv1a(identity, 0xcbf29ce484222325ULL ^ 0x5bd1e9955bd1e995ULL) ^ a);
  char buf[33];
  std::snprintf(buf, sizeof buf, "%016llx%016llx", static_cast<unsigned long long>(a), static_cast<unsigned long long>(b));
  return buf;
}

json run_record(const Job& job, const JobResult& r, int session, double finished_s) {
  json j = {{"id", job.id},
            {"kind", "run"},
            {"label", job.label},
            {"session", session},
            {"batch", job.batch},
            {"ok", r.ok},
            {"message", r.message},
            {"core_seconds", r.core_seconds},
            {"wall_seconds", r.wall_seconds},
            {"worker", r.worker},
            {"finished_s", finished_s},
            {"value", r.value},
            {"spec", job.spec}};
  if (job.predicted_core_seconds > 0) j["predicted_core_seconds"] = job.predicted_core_seconds;
  return j;
}

namespace {

JobResult result_of_record(const json& rec) {
  JobResult r;
  r.id = rec.at("id").get<std::string>();
  r.ok = rec.value("ok", false);
  r.message = rec.value("message", "");
  r.value = rec.contains("value") ? rec.at("value") : json();
  r.core_seconds = rec.value("core_seconds", 0.0);
  r.wall_seconds = rec.value("wall_seconds", 0.0);
  r.worker = rec.value("worker", 0);
  return r;
}

}  // namespace

RunService::RunService(Scheduler& scheduler, RunServiceOptions options)
    : scheduler_(scheduler), options_(std::move(options)), start_(std::chrono::steady_clock::now()) {
  if (!options_.ledger.empty()) {
    ledger_.emplace(options_.ledger, options_.sync_interval_s);
    ledger_at_open_ = ledger_->records().size();
    for (const auto& r : ledger_->records()) session_ = std::max(session_, r.value("session", 0) + 1);
  }
}

std::optional<JobResult> RunService::recorded(const std::string& id) const {
  if (ledger_) {
    if (const json* rec = ledger_->find(id)) return result_of_record(*rec);
    return std::nullopt;
  }
  const auto it = memory_.find(id);
  if (it == memory_.end()) return std::nullopt;
  return it->second;
}

void RunService::record(const Job& job, const JobResult& result, const RunProgress::Snapshot& at_submission) {
  if (ledger_) {
    if (ledger_->find(job.id)) return;  // reuse = false ran it again: the first record stands
    const double finished_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    json rec = run_record(job, result, session_, finished_s);
    // Where in the command it was asked for (the stage structure a schedule simulation replays).
    if (!at_submission.stage.empty()) rec["stage"] = at_submission.stage;
    if (!at_submission.candidate.empty()) rec["candidate"] = at_submission.candidate;
    ledger_->append(rec);
  } else {
    memory_.emplace(job.id, result);
  }
}

void RunService::sync() {
  std::lock_guard<std::recursive_mutex> lock(mutex_);
  if (ledger_) ledger_->sync();
}

void RunService::for_each_recorded(const std::function<void(const Job&, const JobResult&)>& f) const {
  std::lock_guard<std::recursive_mutex> lock(mutex_);
  if (!ledger_) return;
  for (const auto& rec : ledger_->records()) {
    Job job;
    job.id = rec.at("id").get<std::string>();
    job.label = rec.value("label", "");
    job.spec = rec.value("spec", json::object());
    job.batch = rec.value("batch", 0);
    job.predicted_core_seconds = rec.value("predicted_core_seconds", 0.0);
    f(job, result_of_record(rec));
  }
}

RunService::Counters RunService::counters() const {
  std::lock_guard<std::recursive_mutex> lock(mutex_);
  return counters_;
}

std::vector<JobResult> RunService::run(std::vector<Job> jobs, const Executor& executor,
                                       const std::function<void(const RunEvent&)>& on_run) {
  std::lock_guard<std::recursive_mutex> lock(mutex_);
  const int batch = ++counters_.batches;
  for (auto& j : jobs) j.batch = batch;
  progress_.submitted(static_cast<long>(jobs.size()));
  const RunProgress::Snapshot at_submission = progress_.snapshot();
  std::vector<JobResult> results(jobs.size());
  const int total = static_cast<int>(jobs.size());
  int done = 0;
  auto emit = [&](std::size_t i, RunProgress::Source source) {
    const JobResult& r = results[i];
    if (source != RunProgress::Source::Repeated && !r.ok) ++counters_.failures;
    progress_.ended(source, r.ok, source == RunProgress::Source::Executed ? r.core_seconds : 0.0);
    const RunEvent event{i, jobs[i], r, source, ++done, total};
    if (on_run_) on_run_(event);
    if (on_run) on_run(event);
  };

  std::unordered_map<std::string, std::size_t> first;  // id -> first job with it in this batch
  std::vector<std::pair<std::size_t, std::size_t>> duplicates;
  std::vector<std::size_t> to_run;
  for (std::size_t i = 0; i < jobs.size(); ++i) {
    const std::string& id = jobs[i].id;
    if (const auto it = first.find(id); it != first.end()) {
      duplicates.emplace_back(i, it->second);
      continue;
    }
    first.emplace(id, i);
    if (options_.reuse) {
      if (auto r = recorded(id)) {
        const bool repeat = !seen_.insert(id).second;
        if (repeat) {
          r->core_seconds = 0.0;
          r->wall_seconds = 0.0;
          ++counters_.repeats;
        } else {
          ++counters_.resumed;
          counters_.core_seconds += r->core_seconds;
        }
        results[i] = std::move(*r);
        emit(i, repeat ? RunProgress::Source::Repeated : RunProgress::Source::Resumed);
        continue;
      }
    }
    to_run.push_back(i);
  }
  std::vector<Job> batch_jobs;
  batch_jobs.reserve(to_run.size());
  for (std::size_t i : to_run) batch_jobs.push_back(jobs[i]);
  scheduler_.run(batch_jobs, executor, [&](std::size_t k, JobResult r) {
    const std::size_t i = to_run.at(k);
    r.id = jobs[i].id;
    record(jobs[i], r, at_submission);  // on disk before anything else looks at it
    seen_.insert(r.id);
    ++counters_.executed;
    counters_.core_seconds += r.core_seconds;
    counters_.executed_core_seconds += r.core_seconds;
    results[i] = std::move(r);
    emit(i, RunProgress::Source::Executed);
  });
  for (const auto& [i, f] : duplicates) {
    results[i] = results[f];
    results[i].core_seconds = 0.0;
    results[i].wall_seconds = 0.0;
    ++counters_.repeats;
    emit(i, RunProgress::Source::Repeated);
  }
  return results;
}

}  // namespace granevo::runs
