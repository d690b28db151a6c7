#include "granevo/runs/progress.hpp"

#include <cmath>
#include <cstdio>

namespace granevo::runs {

namespace {

std::string duration_text(double s) {
  char buf[32];
  if (s < 90) std::snprintf(buf, sizeof buf, "%.0f s", s);
  else if (s < 5400) std::snprintf(buf, sizeof buf, "%.1f min", s / 60.0);
  else std::snprintf(buf, sizeof buf, "%.1f h", s / 3600.0);
  return buf;
}

}  // namespace

std::string RunProgress::Snapshot::line() const {
  std::string out;
  auto part = [&](const std::string& p) { out += (out.empty() ? "" : " | ") + p; };
  if (!stage.empty()) part(stage + (stage_planned > 0 ? " " + std::to_string(stage_done) + "/" + std::to_string(stage_planned) : ""));
  if (!candidate.empty()) part(candidate);
  std::string runs = "runs " + std::to_string(done) + "/" + std::to_string(planned);
  if (resumed > 0) runs += " (" + std::to_string(resumed) + " resumed)";
  if (failed > 0) runs += ", " + std::to_string(failed) + " failed";
  part(runs);
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.2f core-h", core_seconds / 3600.0);
  part(buf);
  if (eta_s >= 0) part("ETA " + duration_text(eta_s));
  return out;
}

RunProgress::RunProgress() : start_(std::chrono::steady_clock::now()) {}

void RunProgress::set_stage(std::string stage, long planned_runs) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    s_.stage = std::move(stage);
    s_.stage_planned = planned_runs > 0 ? planned_runs : 0;
    s_.stage_done = 0;
    stage_submitted_ = 0;
  }
  notify();
}

void RunProgress::set_candidate(std::string candidate) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    s_.candidate = std::move(candidate);
  }
  notify();
}

void RunProgress::set_total(long planned_runs) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    total_ = planned_runs > 0 ? planned_runs : 0;
  }
  notify();
}

void RunProgress::set_on_update(std::function<void(const Snapshot&)> on_update) {
  std::lock_guard<std::mutex> lock(mutex_);
  on_update_ = std::move(on_update);
}

RunProgress::Snapshot RunProgress::snapshot() const {
  std::lock_guard<std::mutex> lock(mutex_);
  Snapshot s = s_;
  s.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  s.planned = std::max(total_, submitted_);
  s.planned = std::max(s.planned, s.done);
  // Throughput of the runs executed in this session (resumed and repeated runs cost nothing).
  const long left = s.planned - s.done;
  if (left == 0) s.eta_s = 0.0;
  else if (s.executed > 0 && executed_elapsed_s_ > 0) s.eta_s = static_cast<double>(left) * executed_elapsed_s_ / static_cast<double>(s.executed);
  return s;
}

void RunProgress::submitted(long runs) {
  std::lock_guard<std::mutex> lock(mutex_);
  submitted_ += runs;
  stage_submitted_ += runs;
}

void RunProgress::ended(Source source, bool ok, double core_seconds) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++s_.done;
    ++s_.stage_done;
    if (!ok) ++s_.failed;
    if (source == Source::Executed) {
      ++s_.executed;
      s_.core_seconds += std::isfinite(core_seconds) ? core_seconds : 0.0;
      executed_elapsed_s_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    } else if (source == Source::Resumed) {
      ++s_.resumed;
    }
  }
  notify();
}

void RunProgress::notify() {
  std::function<void(const Snapshot&)> f;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    f = on_update_;
  }
  if (f) f(snapshot());
}

}  // namespace granevo::runs
