// The one translation unit of granevo's batch evaluation that includes mpi.h (campaigns and
// the calibration commands both schedule through it).
#include "granevo/runs/mpi.hpp"

#include <mpi.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <deque>
#include <exception>
#include <stdexcept>
#include <thread>

namespace granevo::runs::mpi {
namespace {

constexpr int kTagJob = 1;
constexpr int kTagResult = 2;
constexpr int kTagStop = 3;
// Polling backs off from 20 us to 2 ms: a quick answer is picked up at once, and a rank that
// waits through a 10-second simulation costs no CPU.
constexpr auto kPollFirst = std::chrono::microseconds(20);
constexpr auto kPollMax = std::chrono::microseconds(2000);

void check(int rc, const char* what) {
  if (rc != MPI_SUCCESS) throw std::runtime_error(std::string("MPI error in ") + what);
}

void send_text(const std::string& text, int dest, int tag) {
  check(MPI_Send(text.data(), static_cast<int>(text.size()), MPI_CHAR, dest, tag, MPI_COMM_WORLD), "MPI_Send");
}

/// Waits (sleeping between probes, so an idle rank uses no CPU) for a message from `source`
/// (or any) and returns its text, tag and source.
std::string receive_text(int source, int& tag, int& from) {
  MPI_Status status;
  int flag = 0;
  auto pause = kPollFirst;
  while (true) {
    check(MPI_Iprobe(source, MPI_ANY_TAG, MPI_COMM_WORLD, &flag, &status), "MPI_Iprobe");
    if (flag) break;
    std::this_thread::sleep_for(pause);
    pause = std::min(pause * 2, kPollMax);
  }
  int count = 0;
  MPI_Get_count(&status, MPI_CHAR, &count);
  std::string text(static_cast<std::size_t>(count), '\0');
  check(MPI_Recv(text.data(), count, MPI_CHAR, status.MPI_SOURCE, status.MPI_TAG, MPI_COMM_WORLD, MPI_STATUS_IGNORE),
        "MPI_Recv");
  tag = status.MPI_TAG;
  from = status.MPI_SOURCE;
  return text;
}

std::string job_message(std::size_t index, const Job& job) {
  return nlohmann::json{{"index", index}, {"job", to_json(job)}}.dump();
}

}  // namespace

bool launched_under_mpirun() {
  for (const char* var : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE", "MPI_LOCALNRANKS"})
    if (std::getenv(var)) return true;
  return false;
}

Session::Session() {
  int initialized = 0;
  MPI_Initialized(&initialized);
  if (!initialized) {
    int provided = 0;
    check(MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
    owns_ = true;
  }
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
}

Session::~Session() {
  if (!owns_) return;
  int finalized = 0;
  MPI_Finalized(&finalized);
  if (!finalized) MPI_Finalize();
}

void Session::barrier() const { MPI_Barrier(MPI_COMM_WORLD); }

std::string Session::broadcast(const std::string& x) const {
  int n = static_cast<int>(x.size());
  MPI_Bcast(&n, 1, MPI_INT, 0, MPI_COMM_WORLD);
  std::string out = rank_ == 0 ? x : std::string(static_cast<std::size_t>(n), '\0');
  MPI_Bcast(out.data(), n, MPI_CHAR, 0, MPI_COMM_WORLD);
  return out;
}

MpiScheduler::MpiScheduler(const Session& session) : session_(session) {
  if (session_.rank() != 0) throw std::logic_error("MpiScheduler runs on rank 0 only; other ranks call serve()");
}

MpiScheduler::~MpiScheduler() {
  try {
    shutdown();
  } catch (...) {  // a destructor must not throw; MPI_Finalize reports a broken job anyway
  }
}

int MpiScheduler::concurrency() const { return std::max(1, session_.size() - 1); }

std::string MpiScheduler::name() const {
  return "mpi (" + std::to_string(session_.size()) + " ranks: 1 scheduling, " + std::to_string(concurrency()) +
         " running)";
}

void MpiScheduler::run(const std::vector<Job>& jobs, const Executor& executor, const OnDone& on_done) {
  if (shut_down_) throw std::logic_error("MpiScheduler::run after shutdown");
  if (session_.size() == 1) {
    SerialScheduler().run(jobs, executor, on_done);
    return;
  }
  std::size_t next = 0;
  int busy = 0;
  for (int rank = 1; rank < session_.size() && next < jobs.size(); ++rank, ++busy, ++next)
    send_text(job_message(next, jobs[next]), rank, kTagJob);
  std::exception_ptr error;
  while (busy > 0) {
    int tag = 0, from = 0;
    const std::string text = receive_text(MPI_ANY_SOURCE, tag, from);
    if (tag != kTagResult) throw std::runtime_error("MPI scheduler: unexpected message tag " + std::to_string(tag));
    --busy;
    if (!error && next < jobs.size()) {  // hand out the next job before recording, so the rank never waits
      send_text(job_message(next, jobs[next]), from, kTagJob);
      ++next;
      ++busy;
    }
    if (error) continue;  // draining after a failed on_done
    const auto message = nlohmann::json::parse(text);
    JobResult result = job_result_from_json(message.at("result"));
    result.worker = from;
    try {
      on_done(message.at("index").get<std::size_t>(), std::move(result));
    } catch (...) {
      error = std::current_exception();
    }
  }
  if (error) std::rethrow_exception(error);
}

void MpiScheduler::shutdown() {
  if (shut_down_) return;
  shut_down_ = true;
  for (int rank = 1; rank < session_.size(); ++rank) send_text("", rank, kTagStop);
}

long serve(const Session& session, const Executor& executor) {
  (void)session;
  long served = 0;
  while (true) {
    int tag = 0, from = 0;
    const std::string text = receive_text(0, tag, from);
    if (tag == kTagStop) return served;
    if (tag != kTagJob) throw std::runtime_error("MPI serving rank: unexpected message tag " + std::to_string(tag));
    const auto message = nlohmann::json::parse(text);
    Job job;
    JobResult result;
    try {
      job = job_from_json(message.at("job"));
      result = execute_safely(executor, job);
    } catch (const std::exception& e) {  // a malformed job: never let it end the MPI job
      result.ok = false;
      result.message = std::string("the job could not be read: ") + e.what();
    }
    result.id = job.id;
    send_text(nlohmann::json{{"index", message.value("index", std::size_t{0})}, {"result", to_json(result)}}.dump(), 0,
              kTagResult);
    ++served;
  }
}

int run_distributed(int threads, const Executor& executor, const std::function<int(Scheduler&)>& command) {
  if (!launched_under_mpirun()) {
    ThreadScheduler scheduler(threads);
    return command(scheduler);
  }
  Session session;
  if (session.rank() != 0) {
    (void)serve(session, executor);
    return 0;
  }
  MpiScheduler scheduler(session);
  int code = 0;
  try {
    code = command(scheduler);
  } catch (...) {
    scheduler.shutdown();
    throw;
  }
  scheduler.shutdown();
  return code;
}

}  // namespace granevo::runs::mpi
