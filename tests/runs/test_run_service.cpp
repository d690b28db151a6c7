// The run service: every finished run on disk at once, never run twice, resumed across a
// kill with the costs an uninterrupted session reports; progress counts (unit).
#include <unistd.h>

#include <atomic>
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

#include "granevo/io/files.hpp"
#include "granevo/runs/ledger.hpp"
#include "granevo/runs/run_service.hpp"

using namespace granevo;
using namespace granevo::runs;
namespace fs = std::filesystem;

namespace {

fs::path scratch(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("granevo_runs_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

struct Counting : Executor {
  mutable std::atomic<int> calls{0};
  JobResult execute(const Job& job) const override {
    ++calls;
    JobResult r;
    r.ok = job.spec.value("ok", true);
    r.message = r.ok ? "" : "packing failed";
    r.value = {{"twice", 2 * job.spec.at("x").get<int>()}};
    r.core_seconds = 1.0 + job.spec.at("x").get<int>();
    r.wall_seconds = 0.5;
    return r;
  }
};

Job job(int x, bool ok = true) { return {identity_hash("x=" + std::to_string(x)), "x " + std::to_string(x), {{"x", x}, {"ok", ok}}}; }

}  // namespace

TEST_CASE("the run service records each run at once and never runs it twice, across sessions", "[unit][runs]") {
  const fs::path dir = scratch("service");
  const fs::path ledger = dir / "runs.jsonl";
  Counting exec;
  SerialScheduler serial;
  {
    RunService s(serial, {ledger});
    std::vector<int> seen_in_callback;
    s.set_on_run([&](const RunEvent& e) {
      // The run is on disk before anyone hears of it.
      CHECK(read_ledger(ledger).size() >= static_cast<std::size_t>(e.done));
      seen_in_callback.push_back(static_cast<int>(e.index));
    });
    const auto r = s.run({job(0), job(1), job(2, false)}, exec);
    CHECK(exec.calls == 3);
    CHECK(r[1].value["twice"] == 2);
    CHECK(r[2].message == "packing failed");
    CHECK(seen_in_callback == std::vector<int>{0, 1, 2});
    // Asked again in the same session: not run, and no cost counted again.
    const auto again = s.run({job(1), job(2, false)}, exec);
    CHECK(exec.calls == 3);
    CHECK(again[0].value["twice"] == 2);
    CHECK(again[0].core_seconds == 0.0);
    CHECK_FALSE(again[1].ok);
    const auto c = s.counters();
    CHECK(c.executed == 3);
    CHECK(c.repeats == 2);
    CHECK(c.failures == 1);
    CHECK(c.core_seconds == Approx(1 + 2 + 3));
    CHECK(c.batches == 2);
  }
  const auto records = read_ledger(ledger);
  REQUIRE(records.size() == 3);
  CHECK(records[0]["batch"] == 1);
  CHECK(records[0]["session"] == 1);
  CHECK(records[0]["label"] == "x 0");
  CHECK(records[2]["ok"] == false);

  // A new session on the same ledger (a resume): finished runs come back with their recorded
  // cost the first time (the command consumed them), so totals equal an uninterrupted run.
  RunService t(serial, {ledger});
  CHECK(t.ledger_runs_at_open() == 3);
  const auto r = t.run({job(0), job(3), job(0)}, exec);
  CHECK(exec.calls == 4);  // only x = 3 ran; x = 0 twice in one batch: resumed once, repeated once
  CHECK(r[0].core_seconds == 1.0);
  CHECK(r[2].core_seconds == 0.0);
  CHECK(r[1].value["twice"] == 6);
  const auto c = t.counters();
  CHECK(c.executed == 1);
  CHECK(c.resumed == 1);
  CHECK(c.repeats == 1);
  CHECK(c.core_seconds == Approx(1 + 4));
  CHECK(c.executed_core_seconds == Approx(4));
  CHECK(read_ledger(ledger).back()["session"] == 2);
  fs::remove_all(dir);
}

TEST_CASE("a torn last ledger line (killed mid-write) is dropped and that run is done again", "[unit][runs]") {
  const fs::path dir = scratch("torn");
  const fs::path ledger = dir / "runs.jsonl";
  Counting exec;
  SerialScheduler serial;
  {
    RunService s(serial, {ledger});
    (void)s.run({job(0), job(1)}, exec);
  }
  std::string text = io::read_text(ledger);
  const std::size_t cut = text.rfind('\n', text.size() - 2) + 1;  // start of the last line
  text.resize(cut + (text.size() - cut) / 2);                     // half of it
  io::write_text(ledger, text);
  RunService t(serial, {ledger});
  CHECK(t.repaired_bytes() > 0);
  CHECK(t.ledger_runs_at_open() == 1);
  const auto r = t.run({job(0), job(1)}, exec);
  CHECK(exec.calls == 3);
  CHECK(r[1].value["twice"] == 2);
  CHECK(read_ledger(ledger).size() == 2);
  fs::remove_all(dir);
}

TEST_CASE("without a ledger the service keeps finished runs in memory, reuse can be switched off", "[unit][runs]") {
  Counting exec;
  ThreadScheduler pool(2);
  RunService s(pool);
  (void)s.run({job(0), job(1), job(2)}, exec);
  (void)s.run({job(2), job(3)}, exec);
  CHECK(exec.calls == 4);
  RunService fresh(pool, {{}, false});
  (void)fresh.run({job(0)}, exec);
  (void)fresh.run({job(0)}, exec);
  CHECK(exec.calls == 6);
}

TEST_CASE("progress: runs done of planned, failures, core time and an ETA from the throughput", "[unit][runs]") {
  Counting exec;
  SerialScheduler serial;
  RunService s(serial);
  auto& p = s.progress();
  p.set_total(10);
  p.set_stage("screening", 4);
  p.set_candidate("friction");
  int updates = 0;
  p.set_on_update([&](const RunProgress::Snapshot&) { ++updates; });
  (void)s.run({job(0), job(1), job(2, false), job(3)}, exec);
  const auto snap = p.snapshot();
  CHECK(updates >= 4);
  CHECK(snap.done == 4);
  CHECK(snap.planned == 10);
  CHECK(snap.stage_done == 4);
  CHECK(snap.failed == 1);
  CHECK(snap.core_seconds == Approx(1 + 2 + 3 + 4));
  CHECK(snap.eta_s >= 0.0);
  const std::string line = snap.line();
  CHECK_THAT(line, Catch::StartsWith("screening 4/4 | friction | runs 4/10, 1 failed | 0.00 core-h | ETA"));
  // Submitted beyond the plan: the plan grows with what was asked for.
  (void)s.run({job(4), job(5), job(6), job(7), job(8), job(9), job(10)}, exec);
  CHECK(p.snapshot().planned == 11);
  CHECK(p.snapshot().eta_s == 0.0);
}
