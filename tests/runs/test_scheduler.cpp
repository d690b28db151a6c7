// The run service's scheduler core and the one place seeds are derived (unit).
#include <catch2/catch.hpp>
#include <atomic>
#include <set>
#include <stdexcept>
#include <thread>

#include "granevo/runs/scheduler.hpp"
#include "granevo/seeds.hpp"

using namespace granevo;
using namespace granevo::runs;
using nlohmann::json;

namespace {

JobResult succeeded() {
  JobResult r;
  r.ok = true;
  return r;
}

std::vector<Job> square_jobs(int n) {
  std::vector<Job> jobs;
  for (int i = 0; i < n; ++i) jobs.push_back({"j" + std::to_string(i), "", {{"x", i}}});
  return jobs;
}

// Squares x; odd jobs sleep a little so completion order differs from submission order.
const CallableExecutor kSquare([](const Job& job) {
  const int x = job.spec.at("x").get<int>();
  if (x % 2) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  JobResult r;
  r.ok = x != 7;
  r.message = r.ok ? "" : "seven fails";
  r.value = x * x;
  return r;
});

}  // namespace

TEST_CASE("seeds are the ones every module used before (results unchanged to the last digit)", "[unit][runs]") {
  // Golden values from the formulas that lived in liggghts_simulator.cpp (engine_seed),
  // dem/deck.cpp (derive_seeds), campaign.cpp (replicate_seed) and dem/triaxial.cpp.
  CHECK(seeds::for_experiment("tri_p040k", 1) == 1461666172ULL);
  CHECK(seeds::for_experiment("exp3", 12345) == 3521733223ULL);
  CHECK(seeds::deck(7, 2) == std::array<std::uint32_t, 3>{973108937u, 1667603869u, 1087443179u});
  CHECK(seeds::campaign_replicate(5, 3, 2, 1, true) == 1503907654ULL);
  CHECK(seeds::campaign_replicate(5, 3, 2, 1, false) == 692924528ULL);
  CHECK(seeds::for_shape(40, 0x1234abcdULL) == 9316986691985561699ULL);
  CHECK(seeds::next_prime(100000) == 100003u);
  CHECK(seeds::replicates(4, 3) == std::vector<std::uint64_t>{4, 5, 6});
  // Replacement seeds: deterministic, distinct per attempt, never the replicate's own seed.
  const std::uint64_t s = seeds::for_experiment("tri_p040k", 1);
  std::set<std::uint64_t> seen{s};
  for (int a = 1; a <= 5; ++a) {
    CHECK(seeds::replacement(s, a) == seeds::replacement(s, a));
    CHECK(seen.insert(seeds::replacement(s, a)).second);
    CHECK(seeds::replacement(s, a) >= 1);
    CHECK(seeds::replacement(s, a) <= 4000000000ULL);
  }
}

TEST_CASE("serial and threaded schedulers run every job once and report each with its index", "[unit][runs]") {
  const auto jobs = square_jobs(40);
  SerialScheduler serial;
  ThreadScheduler pool(3);
  for (Scheduler* s : std::vector<Scheduler*>{&serial, &pool}) {
    INFO(s->name());
    const auto results = run_in_order(*s, jobs, kSquare);
    REQUIRE(results.size() == jobs.size());
    for (int i = 0; i < 40; ++i) {
      CHECK(results[i].id == "j" + std::to_string(i));
      CHECK(results[i].value.get<int>() == i * i);
      CHECK(results[i].ok == (i != 7));
    }
  }
  CHECK(pool.concurrency() == 3);
  CHECK(pool.name() == "3 threads");
}

TEST_CASE("a thread pool keeps its threads from batch to batch", "[unit][runs]") {
  // A DEM worker process lives as long as the thread that started it: the same threads must
  // serve every batch.
  ThreadScheduler pool(2);
  std::mutex m;
  std::set<std::thread::id> ids;
  const CallableExecutor who([&](const Job&) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
    std::lock_guard<std::mutex> lock(m);
    ids.insert(std::this_thread::get_id());
    return succeeded();
  });
  for (int batch = 0; batch < 5; ++batch) (void)run_in_order(pool, square_jobs(6), who);
  CHECK(ids.size() <= 2);
  CHECK(ids.count(std::this_thread::get_id()) == 0);
}

TEST_CASE("an executor that throws is a failed job, and an on_done that throws ends the batch cleanly", "[unit][runs]") {
  const CallableExecutor thrower([](const Job& job) -> JobResult {
    if (job.id == "j3") throw std::runtime_error("boom");
    return succeeded();
  });
  ThreadScheduler pool(2);
  const auto r = run_in_order(pool, square_jobs(6), thrower);
  CHECK_FALSE(r[3].ok);
  CHECK(r[3].id == "j3");
  CHECK(r[3].message == "the run threw: boom");
  CHECK(r[2].ok);
  int delivered = 0;
  CHECK_THROWS_WITH(pool.run(square_jobs(20), kSquare,
                             [&](std::size_t, JobResult) {
                               if (++delivered == 2) throw std::runtime_error("ledger full");
                             }),
                    "ledger full");
  // The pool is still usable afterwards.
  CHECK(run_in_order(pool, square_jobs(4), kSquare)[3].value.get<int>() == 9);
}

TEST_CASE("jobs and results round-trip through JSON (what travels between MPI ranks)", "[unit][runs]") {
  Job j{"id1", "tri seed 2", {{"a", 1.5}}, 4, 12.5};
  const Job k = job_from_json(to_json(j));
  CHECK(k.id == "id1");
  CHECK(k.label == "tri seed 2");
  CHECK(k.spec == j.spec);
  CHECK(k.batch == 4);
  CHECK(k.predicted_core_seconds == 12.5);
  JobResult r{"id1", false, "no", {{"v", 2}}, 3.25, 4.5, 2};
  const JobResult s = job_result_from_json(to_json(r));
  CHECK(s.id == "id1");
  CHECK_FALSE(s.ok);
  CHECK(s.message == "no");
  CHECK(s.value == r.value);
  CHECK(s.core_seconds == 3.25);
  CHECK(s.wall_seconds == 4.5);
  CHECK(s.worker == 2);
}
