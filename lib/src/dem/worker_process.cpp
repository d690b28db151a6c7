// Isolation: the triaxial test in a worker process (granevo-dem-worker), so that LIGGGHTS
// ending its process on a deck error, a crash or a hang costs one failed evaluation, not the
// caller. The worker is exec'd with a scrubbed environment: a child of an mpirun rank would
// otherwise inherit OMPI_/PMIX_ variables and try to join the parent's MPI job.
//
// Two modes. By default each calling thread keeps one long-lived worker (`--serve`): jobs go
// to it and progress and completions come back over a socket pair, LIGGGHTS is opened and
// closed inside it for every run, and the process start, library load and MPI start-up are
// paid once per worker instead of once per evaluation. A worker that dies (LIGGGHTS' exit on
// a deck error, a crash) or runs past the timeout is replaced; it is recycled after
// RunOptions::worker_max_runs runs to bound its memory. RunOptions::reuse_worker = false
// starts one worker per evaluation (the original behaviour).
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <thread>

#include "granevo/dem/deck.hpp"
#include "granevo/dem/engine.hpp"
#include "granevo/error.hpp"
#include "granevo/io/files.hpp"
#include "triaxial_internal.hpp"

extern char** environ;

namespace granevo::dem::detail {

namespace fs = std::filesystem;

namespace {

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double process_cpu_seconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

double rusage_seconds(const rusage& u) {
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

bool executable(const fs::path& p) { return !p.empty() && ::access(p.c_str(), X_OK) == 0 && fs::is_regular_file(p); }

fs::path find_worker(const RunOptions& o) {
  if (!o.worker.empty()) {
    if (!executable(o.worker)) throw InputError("worker", "must be the granevo-dem-worker executable", o.worker.string());
    return o.worker;
  }
  if (const char* env = std::getenv("GRANEVO_DEM_WORKER"); env && *env) {
    if (!executable(env)) throw InputError("GRANEVO_DEM_WORKER", "must name the granevo-dem-worker executable", env);
    return env;
  }
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  std::vector<fs::path> candidates;
  if (!ec) candidates.push_back(self.parent_path() / "granevo-dem-worker");
#ifdef GRANEVO_DEM_WORKER_INSTALL_PATH
  candidates.emplace_back(GRANEVO_DEM_WORKER_INSTALL_PATH);
#endif
#ifdef GRANEVO_DEM_WORKER_BUILD_PATH
  candidates.emplace_back(GRANEVO_DEM_WORKER_BUILD_PATH);
#endif
  for (const auto& c : candidates)
    if (executable(c)) return c;
  throw InputError("worker", "granevo-dem-worker not found (set GRANEVO_DEM_WORKER or RunOptions::worker)",
                   candidates.empty() ? "-" : candidates.front().string());
}

// The environment for the worker: everything but the variables of a surrounding MPI job.
std::vector<std::string> clean_environment() {
  static const char* prefixes[] = {"OMPI_", "PMIX_", "PMI_", "OPAL_", "PRTE_", "ORTE_", "HYDRA_", "MPIR_", "SLURM_STEP_"};
  std::vector<std::string> env;
  for (char** e = environ; e && *e; ++e) {
    const std::string var = *e;
    bool mpi = false;
    for (const char* p : prefixes) mpi = mpi || var.rfind(p, 0) == 0;
    if (!mpi) env.push_back(var);
  }
  return env;
}

std::string tail(const fs::path& file, std::size_t max_chars) {
  std::ifstream in(file);
  std::stringstream s;
  s << in.rdbuf();
  std::string text = s.str();
  if (text.size() > max_chars) text = "..." + text.substr(text.size() - max_chars);
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
  return text;
}

// A progress line: stage TAB strain TAB fraction TAB detail.
std::string progress_line(const Progress& p) {
  std::ostringstream line;
  line.precision(6);
  line << p.stage << '\t' << p.strain << '\t' << p.fraction << '\t' << p.detail << '\n';
  return line.str();
}

void report_progress(const std::string& line, const RunOptions& o) {
  if (!o.on_progress) return;
  std::istringstream in(line);
  Progress p;
  std::string strain, fraction;
  std::getline(in, p.stage, '\t');
  std::getline(in, strain, '\t');
  std::getline(in, fraction, '\t');
  std::getline(in, p.detail);
  try {
    p.strain = std::stod(strain);
    p.fraction = std::stod(fraction);
  } catch (const std::exception&) {
    return;
  }
  o.on_progress(p);
}

// Puts `fd` at `target` in a freshly forked child (async-signal-safe calls only), clearing
// close-on-exec even where the descriptor already is `target`.
void place_fd(int fd, int target) {
  if (fd == target) ::fcntl(fd, F_SETFD, 0);
  else ::dup2(fd, target);
}

// Forks and execs the worker with `args`; in the child `channel` becomes descriptor 3,
// stdin and stdout /dev/null and stderr `stderr_path` (or /dev/null). The child dies with
// the thread that started it (PR_SET_PDEATHSIG).
pid_t spawn_worker(const fs::path& worker, const std::vector<std::string>& args, int channel, const fs::path& stderr_path) {
  const auto env = clean_environment();
  std::vector<char*> envp;
  for (const auto& e : env) envp.push_back(const_cast<char*>(e.c_str()));
  envp.push_back(nullptr);
  const std::string worker_s = worker.string();
  std::vector<char*> argv{const_cast<char*>(worker_s.c_str())};
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const std::string err_s = stderr_path.string();
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error(std::string("fork: ") + std::strerror(errno));
  if (pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(127);
    place_fd(channel, 3);
    const int devnull = ::open("/dev/null", O_RDWR);
    const int err = err_s.empty() ? -1 : ::open(err_s.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(devnull, 0);
    ::dup2(devnull, 1);
    ::dup2(err >= 0 ? err : devnull, 2);
    ::execve(worker_s.c_str(), argv.data(), envp.data());
    ::_exit(127);
  }
  return pid;
}

// What a worker that did not deliver a result left behind, as a failed result.
TriaxialResult failed_result(std::uint64_t seed, const fs::path& run_dir, bool timed_out, double timeout, int status,
                             bool have_status, std::string message) {
  TriaxialResult result;
  result.status = "failed";
  result.seed = seed;
  result.run_dir = run_dir.string();
  result.log_path = (run_dir / "log").string();
  const std::string engine_error = engine_error_from_log(run_dir / "log");
  if (timed_out) {
    result.message = "timed out after " + to_message(timeout) + " s (worker killed)";
  } else if (!engine_error.empty()) {
    result.message = "LIGGGHTS: " + engine_error;
  } else if (!message.empty()) {
    result.message = std::move(message);
  } else {
    const std::string how = !have_status             ? "died"
                            : WIFSIGNALED(status)    ? "was killed by signal " + std::to_string(WTERMSIG(status))
                                                     : "exited with status " + std::to_string(WEXITSTATUS(status));
    const std::string err = tail(run_dir / "worker.stderr", 600);
    result.message = "the worker " + how + (err.empty() ? "" : ": " + err);
  }
  return result;
}

// ---------------------------------------------------------------------------------------------
// One worker per evaluation (RunOptions::reuse_worker = false).

TriaxialResult run_fresh_worker(const fs::path& worker, const fs::path& run_dir, const fs::path& job,
                                std::uint64_t seed, const RunOptions& options, double start) {
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) throw std::runtime_error(std::string("pipe: ") + std::strerror(errno));
  pid_t pid = -1;
  try {
    pid = spawn_worker(worker, {job.string(), "3"}, fds[1], run_dir / "worker.stderr");
  } catch (...) {
    ::close(fds[0]), ::close(fds[1]);
    throw;
  }
  ::close(fds[1]);

  std::string buffer;
  bool timed_out = false, exited = false;
  const double timeout = options.timeout_s;
  int status = 0;
  rusage usage{};
  while (true) {
    int wait_ms = 500;
    if (timeout > 0) {
      const double left = timeout - (now_seconds() - start);
      if (left <= 0) {
        ::kill(pid, SIGKILL);
        timed_out = true;
        break;
      }
      wait_ms = static_cast<int>(std::min(500.0, left * 1000.0 + 1));
    }
    pollfd pfd{fds[0], POLLIN, 0};
    const int ready = ::poll(&pfd, 1, wait_ms);
    if (ready > 0) {
      char chunk[4096];
      const ssize_t n = ::read(fds[0], chunk, sizeof chunk);
      if (n > 0) {
        buffer.append(chunk, static_cast<std::size_t>(n));
        for (std::size_t nl; (nl = buffer.find('\n')) != std::string::npos; buffer.erase(0, nl + 1))
          report_progress(buffer.substr(0, nl), options);
        continue;
      }
      if (n == 0) break;  // the worker closed the pipe: it has exited or is exiting
    }
    if (ready < 0 && errno != EINTR) break;
    if (::wait4(pid, &status, WNOHANG, &usage) == pid) {
      exited = true;
      break;
    }
  }
  ::close(fds[0]);
  if (!exited) ::wait4(pid, &status, 0, &usage);
  const double child_cpu = rusage_seconds(usage);

  const fs::path result_file = run_dir / "result.json";
  const bool clean_exit = WIFEXITED(status) && WEXITSTATUS(status) == 0;
  std::string message;
  if (!timed_out && clean_exit && fs::exists(result_file)) {
    try {
      TriaxialResult result = TriaxialResult::from_json(io::read_json(result_file));
      // The evaluation's whole cost: the worker's start and library load included.
      result.worker_start_core_seconds = std::max(0.0, child_cpu - result.core_seconds);
      result.core_seconds = child_cpu;
      result.wall_seconds = now_seconds() - start;
      result.worker_reused = false;
      result.worker_run = 1;
      return result;
    } catch (const std::exception& e) {
      message = std::string("unreadable worker result: ") + e.what();
    }
  }
  TriaxialResult result = failed_result(seed, run_dir, timed_out, timeout, status, true, message);
  result.core_seconds = child_cpu;
  result.wall_seconds = now_seconds() - start;
  return result;
}

// ---------------------------------------------------------------------------------------------
// A long-lived worker (granevo-dem-worker --serve 3). Jobs: one JSON line each. Replies:
// "P\t<progress line>", then "D\t<cpu seconds of the process so far>\t<resident bytes>" when
// RUN_DIR/result.json is written, or "E\t<message>" when the job threw.

class ServeWorker {
public:
  explicit ServeWorker(fs::path exe) : exe_(std::move(exe)) {
    int fds[2];
    if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, fds) != 0)
      throw std::runtime_error(std::string("socketpair: ") + std::strerror(errno));
    try {
      pid_ = spawn_worker(exe_, {"--serve", "3"}, fds[1], {});
    } catch (...) {
      ::close(fds[0]), ::close(fds[1]);
      throw;
    }
    ::close(fds[1]);
    fd_ = fds[0];
  }
  ~ServeWorker() { shutdown(); }
  ServeWorker(const ServeWorker&) = delete;
  ServeWorker& operator=(const ServeWorker&) = delete;

  const fs::path& exe() const { return exe_; }
  int runs() const { return runs_; }
  bool alive() const { return pid_ > 0; }

  struct Outcome {
    enum Kind { Done, Error, Died, TimedOut } kind = Died;
    double cpu_seconds = 0.0;  ///< the worker's CPU time this job cost (its start-up included on its first job)
    double start_cpu_seconds = 0.0;
    std::string message;
    int status = 0;
    bool have_status = false;
  };

  // Sends one job and waits for its end. Died/TimedOut leave the worker reaped (not alive).
  Outcome run(const std::string& job_line, const RunOptions& options, double start) {
    Outcome out;
    ++runs_;
    if (!send_all(job_line + "\n")) return died(out);
    const double timeout = options.timeout_s;
    while (true) {
      for (std::size_t nl; (nl = buffer_.find('\n')) != std::string::npos;) {
        const std::string line = buffer_.substr(0, nl);
        buffer_.erase(0, nl + 1);
        if (line.rfind("P\t", 0) == 0) {
          report_progress(line.substr(2), options);
        } else if (line.rfind("D\t", 0) == 0) {
          std::istringstream in(line.substr(2));
          double cpu = 0, rss = 0, job_start_cpu = 0;
          in >> cpu >> rss >> job_start_cpu;
          out.kind = Outcome::Done;
          out.cpu_seconds = cpu - cpu_reported_;
          out.start_cpu_seconds = runs_ == 1 ? job_start_cpu : 0.0;
          cpu_reported_ = cpu;
          resident_bytes_ = rss;
          return out;
        } else if (line.rfind("E\t", 0) == 0) {
          out.kind = Outcome::Error;
          out.message = line.substr(2);
          return out;
        }
      }
      int wait_ms = 1000;
      if (timeout > 0) {
        const double left = timeout - (now_seconds() - start);
        if (left <= 0) {
          kill_now();
          out.kind = Outcome::TimedOut;
          return out;
        }
        wait_ms = static_cast<int>(std::min(1000.0, left * 1000.0 + 1));
      }
      pollfd pfd{fd_, POLLIN, 0};
      const int ready = ::poll(&pfd, 1, wait_ms);
      if (ready < 0 && errno != EINTR) return died(out);
      if (ready <= 0) continue;
      char chunk[8192];
      const ssize_t n = ::read(fd_, chunk, sizeof chunk);
      if (n > 0) {
        buffer_.append(chunk, static_cast<std::size_t>(n));
        continue;
      }
      if (n == 0 || (n < 0 && errno != EINTR && errno != EAGAIN)) return died(out);
    }
  }

  double resident_bytes() const { return resident_bytes_; }

  // Closes the job channel: the worker finishes and exits; killed if it does not within 5 s.
  void shutdown() {
    if (fd_ >= 0) ::close(fd_), fd_ = -1;
    if (pid_ <= 0) return;
    for (int i = 0; i < 500; ++i) {
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    kill_now();
  }

private:
  bool send_all(const std::string& text) {
    std::size_t sent = 0;
    while (sent < text.size()) {
      const ssize_t n = ::send(fd_, text.data() + sent, text.size() - sent, MSG_NOSIGNAL);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) return false;
      sent += static_cast<std::size_t>(n);
    }
    return true;
  }
  Outcome& died(Outcome& out) {
    out.kind = Outcome::Died;
    if (fd_ >= 0) ::close(fd_), fd_ = -1;
    if (pid_ > 0) {
      // The channel closed: the worker has exited or is exiting (LIGGGHTS' exit() on an error).
      int status = 0;
      for (int i = 0; i < 300 && pid_ > 0; ++i) {
        if (::waitpid(pid_, &status, WNOHANG) == pid_) {
          out.status = status, out.have_status = true, pid_ = -1;
          break;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
      if (pid_ > 0) kill_now();
    }
    return out;
  }
  void kill_now() {
    if (fd_ >= 0) ::close(fd_), fd_ = -1;
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      int status = 0;
      ::waitpid(pid_, &status, 0);
      pid_ = -1;
    }
  }

  fs::path exe_;
  pid_t pid_ = -1;
  int fd_ = -1;
  int runs_ = 0;
  double cpu_reported_ = 0.0;
  double resident_bytes_ = 0.0;
  std::string buffer_;
};

// The calling thread's worker (one per thread: a thread pool gets one each, an MPI rank one).
thread_local std::unique_ptr<ServeWorker> t_worker;

TriaxialResult run_reused_worker(const fs::path& worker, const fs::path& run_dir, const nlohmann::json& job,
                                 std::uint64_t seed, const RunOptions& options, double start) {
  const bool fresh = !t_worker || !t_worker->alive() || t_worker->exe() != worker;
  if (fresh) {
    t_worker.reset();
    t_worker = std::make_unique<ServeWorker>(worker);
  }
  ServeWorker& w = *t_worker;
  const ServeWorker::Outcome out = w.run(job.dump(), options, start);
  const int run_index = w.runs();
  TriaxialResult result;
  std::string message;
  if (out.kind == ServeWorker::Outcome::Done) {
    try {
      result = TriaxialResult::from_json(io::read_json(run_dir / "result.json"));
      result.core_seconds = out.cpu_seconds;
      result.worker_start_core_seconds = out.start_cpu_seconds;
      result.wall_seconds = now_seconds() - start;
      result.worker_reused = run_index > 1;
      result.worker_run = run_index;
      const bool recycle = run_index >= options.worker_max_runs ||
                           (options.worker_max_resident_bytes > 0 && w.resident_bytes() > options.worker_max_resident_bytes);
      if (recycle) t_worker.reset();
      return result;
    } catch (const std::exception& e) {
      message = std::string("unreadable worker result: ") + e.what();
    }
  } else if (out.kind == ServeWorker::Outcome::Error) {
    message = "the worker failed: " + out.message;
  }
  // Anything but a clean result: this worker is not trusted with another job.
  t_worker.reset();
  result = failed_result(seed, run_dir, out.kind == ServeWorker::Outcome::TimedOut, options.timeout_s, out.status,
                         out.have_status, message);
  result.wall_seconds = now_seconds() - start;
  result.worker_run = run_index;
  return result;
}

// A job as the worker reads it.
struct Job {
  Particle particle;
  TriaxialProtocol protocol;
  std::uint64_t seed = 0;
  RunOptions options;
};

Job parse_job(const nlohmann::json& job) {
  Job j;
  j.particle.cluster.sphere_radius = job.at("particle").at("sphere_radius").get<double>();
  j.particle.cluster.centers.clear();
  for (const auto& c : job.at("particle").at("centers"))
    j.particle.cluster.centers.emplace_back(c.at(0).get<double>(), c.at(1).get<double>(), c.at(2).get<double>());
  j.protocol = TriaxialProtocol::from_json(job.at("protocol"));
  j.seed = job.at("seed").get<std::uint64_t>();
  j.options.run_dir = job.at("run_dir").get<std::string>();
  j.options.isolated = false;
  j.options.timeout_s = job.value("timeout_s", 0.0);
  return j;
}

bool write_all(int fd, const std::string& s) {
  std::size_t done = 0;
  while (done < s.size()) {
    const ssize_t n = ::write(fd, s.data() + done, s.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    done += static_cast<std::size_t>(n);
  }
  return true;
}

long resident_bytes_now() {
  long pages = 0, resident = 0;
  if (FILE* f = std::fopen("/proc/self/statm", "r")) {
    if (std::fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = 0;
    std::fclose(f);
  }
  return resident * ::sysconf(_SC_PAGESIZE);
}

}  // namespace

TriaxialResult run_isolated(const Particle& particle, const TriaxialProtocol& protocol, std::uint64_t seed,
                            const RunOptions& options) {
  const double start = now_seconds();
  // Everything that can be checked without LIGGGHTS fails here, in the caller, as InputError.
  check_triaxial_input(particle, protocol);
  if (options.worker_max_runs < 1)
    throw InputError("worker_max_runs", "must be >= 1", std::to_string(options.worker_max_runs));
  const auto [template_text, template_name] = load_template(protocol);
  const fs::path run_dir = fs::absolute(options.run_dir).lexically_normal();
  {
    const CellDesign cell = design_cell(protocol, particle);
    (void)render_triaxial_deck(template_text, template_name, {protocol, particle, cell, derive_seeds(seed, 0), run_dir.string()});
  }
  const fs::path worker = find_worker(options);
  fs::create_directories(run_dir);
  const fs::path job_file = run_dir / "job.json", result_file = run_dir / "result.json";
  fs::remove(result_file);
  const nlohmann::json job = job_to_json(particle, protocol, seed, options);
  io::write_json(job_file, job);  // what the run was, for a rerun by hand

  TriaxialResult result = options.reuse_worker ? run_reused_worker(worker, run_dir, job, seed, options, start)
                                               : run_fresh_worker(worker, run_dir, job_file, seed, options, start);
  // result.json says what the caller gets (the costs measured from here).
  io::write_json(result_file, result.to_json(result.ok()));
  return result;
}

int worker_main(const fs::path& job_file, int progress_fd) {
  Job j = parse_job(io::read_json(job_file));
  if (progress_fd >= 0) {
    j.options.on_progress = [progress_fd](const Progress& p) { (void)write_all(progress_fd, progress_line(p)); };
  }
  (void)run_in_process(j.particle, j.protocol, j.seed, j.options);
  return 0;
}

int worker_serve(int fd) {
  const int devnull = ::open("/dev/null", O_WRONLY | O_CLOEXEC);
  // MPI's start-up before the first job arrives (while the caller prepares it).
  initialize_engine_runtime();
  std::string buffer;
  char chunk[65536];
  while (true) {
    const std::size_t nl = buffer.find('\n');
    if (nl == std::string::npos) {
      const ssize_t n = ::read(fd, chunk, sizeof chunk);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) return 0;  // the caller closed the channel (or is gone)
      buffer.append(chunk, static_cast<std::size_t>(n));
      continue;
    }
    const std::string line = buffer.substr(0, nl);
    buffer.erase(0, nl + 1);
    const double job_start_cpu = process_cpu_seconds();
    std::string reply;
    try {
      Job j = parse_job(nlohmann::json::parse(line));
      // This job's stderr (LIGGGHTS writes some errors there) to RUN_DIR/worker.stderr.
      const int err = ::open((j.options.run_dir / "worker.stderr").c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
      if (err >= 0) ::dup2(err, 2), ::close(err);
      j.options.on_progress = [fd](const Progress& p) { (void)write_all(fd, "P\t" + progress_line(p)); };
      (void)run_in_process(j.particle, j.protocol, j.seed, j.options);
      std::ostringstream d;
      d.precision(17);
      d << "D\t" << process_cpu_seconds() << '\t' << resident_bytes_now() << '\t' << job_start_cpu << '\n';
      reply = d.str();
    } catch (const std::exception& e) {
      std::string what = e.what();
      for (auto& c : what)
        if (c == '\n') c = ' ';
      reply = "E\t" + what + "\n";
    }
    if (devnull >= 0) ::dup2(devnull, 2);
    if (!write_all(fd, reply)) return 0;
  }
}

}  // namespace granevo::dem::detail
