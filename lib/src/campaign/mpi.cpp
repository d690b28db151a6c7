// The one translation unit of granevo's batch evaluation that includes mpi.h.
#include "granevo/campaign/mpi.hpp"

#include <mpi.h>

#include <chrono>
#include <cstdlib>
#include <algorithm>
#include <deque>
#include <stdexcept>
#include <thread>

namespace granevo::campaign::mpi {
namespace {

constexpr int kTagTask = 1;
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

MpiEvaluator::MpiEvaluator(const Session& session) : session_(session) {
  if (session_.rank() != 0) throw std::logic_error("MpiEvaluator runs on rank 0 only; other ranks call serve()");
}

int MpiEvaluator::concurrency() const { return std::max(1, session_.size() - 1); }

void MpiEvaluator::evaluate(const std::vector<Task>& tasks, const Fitness& fitness,
                            const std::function<void(const TaskResult&)>& on_result) {
  if (session_.size() == 1) {
    SerialEvaluator().evaluate(tasks, fitness, on_result);
    return;
  }
  std::deque<const Task*> queue;
  for (const auto& t : tasks) queue.push_back(&t);
  int busy = 0;
  for (int worker = 1; worker < session_.size() && !queue.empty(); ++worker, ++busy) {
    send_text(to_json(*queue.front()).dump(), worker, kTagTask);
    queue.pop_front();
  }
  while (busy > 0) {
    int tag = 0, from = 0;
    const std::string text = receive_text(MPI_ANY_SOURCE, tag, from);
    if (tag != kTagResult) throw std::runtime_error("MPI scheduler: unexpected message tag " + std::to_string(tag));
    --busy;
    if (!queue.empty()) {  // hand out the next task before processing, so the worker never waits
      send_text(to_json(*queue.front()).dump(), from, kTagTask);
      queue.pop_front();
      ++busy;
    }
    on_result(task_result_from_json(nlohmann::json::parse(text)));
  }
}

void MpiEvaluator::shutdown() {
  if (shut_down_) return;
  shut_down_ = true;
  for (int worker = 1; worker < session_.size(); ++worker) send_text("", worker, kTagStop);
}

long serve(const Session& session, const Fitness& fitness) {
  long served = 0;
  while (true) {
    int tag = 0, from = 0;
    const std::string text = receive_text(0, tag, from);
    if (tag == kTagStop) return served;
    if (tag != kTagTask) throw std::runtime_error("MPI worker: unexpected message tag " + std::to_string(tag));
    TaskResult result;
    try {
      result = fitness.evaluate(task_from_json(nlohmann::json::parse(text)));
    } catch (const std::exception& e) {  // a fitness must not throw; never let one end the job
      result.id = nlohmann::json::parse(text).value("id", "");
      result.ok = false;
      result.message = std::string("evaluation threw: ") + e.what();
    }
    send_text(to_json(result).dump(), 0, kTagResult);
    ++served;
  }
  (void)session;
}

}  // namespace granevo::campaign::mpi
