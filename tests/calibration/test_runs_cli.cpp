// The calibration commands on the run service with the engine: `mpirun -np 3 granevo diagnose`,
// killed with SIGKILL in the middle (the whole job: mpirun, its ranks and their LIGGGHTS
// workers, as a batch system's time limit does) and continued with `mpirun -np 3 granevo
// resume DIR`, gives the serial uninterrupted diagnosis, with every run once and bit-identical
// curves ([mpi][dem]: two experiments of 64 triangle trimers to 2 % strain, 2 fitting + 2
// held-out seeds, candidates friction and rolling resistance with a budget of 2: ~28 runs of
// ~2 core-s per diagnosis).
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <set>
#include <thread>

#include "cli.hpp"
#include "granevo/calibration/dataset.hpp"
#include "granevo/io/files.hpp"
#include "granevo/runs/ledger.hpp"

using namespace granevo;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

const std::string kMpirun = "mpirun --allow-run-as-root --oversubscribe -np 3";

// A result file without what depends on the machine or the output folder: every core-time
// figure removed, the folder's name (in failed runs' messages) replaced.
json physics(json j, const std::string& folder) {
  if (j.is_object()) {
    json out = json::object();
    for (auto& [k, v] : j.items())
      // Costs and the plan's wall times (which depend on the ranks: serial vs mpirun) are not
      // physics, nor the plan's list of its largest costs (ordered by those costs: candidates of
      // nearly equal cost, friction and packing_friction, swap places when a resumed plan prices
      // runs from the ledger).
      if (k.find("core_seconds") == std::string::npos && k.find("core_hours") == std::string::npos &&
          k.find("wall_hours") == std::string::npos && k.find("wall_seconds") == std::string::npos && k != "largest")
        out[k] = physics(v, folder);
    return out;
  }
  if (j.is_array())
    for (auto& v : j) v = physics(v, folder);
  if (j.is_string()) {
    std::string s = j.get<std::string>();
    for (std::size_t at; (at = s.find(folder)) != std::string::npos;) s.replace(at, folder.size(), "OUT");
    return s;
  }
  return j;
}

// The processes whose command line mentions `needle` (here: the job's output folder, which
// every rank of the job has among its arguments).
std::vector<pid_t> processes_with(const std::string& needle) {
  std::vector<pid_t> out;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator("/proc", ec)) {
    const std::string name = entry.path().filename().string();
    if (name.empty() || name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream f(entry.path() / "cmdline", std::ios::binary);
    const std::string cmdline((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    if (cmdline.find(needle) != std::string::npos) out.push_back(static_cast<pid_t>(std::stol(name)));
  }
  return out;
}

std::vector<std::string> diagnose_args(const fs::path& data, const fs::path& out) {
  return {"diagnose", data.string(), "--out", out.string(), "--seeds", "2", "--validation-seeds", "2", "--budget", "2",
          "--candidates", "friction,rolling_resistance", "--measured-sample-factor", "0.25", "--no-plot", "--quiet"};
}

std::map<std::string, json> runs_by_id(const fs::path& ledger) {
  std::map<std::string, json> out;
  for (const auto& r : runs::read_ledger(ledger)) {
    INFO(r["id"]);
    CHECK(out.emplace(r["id"].get<std::string>(), r).second);  // each run once
  }
  return out;
}

}  // namespace

TEST_CASE("mpirun -np 3 diagnose, killed with SIGKILL and resumed, equals the serial diagnosis (engine)",
          "[mpi][dem][calibration]") {
  const fs::path base = fs::temp_directory_path() / ("granevo_runs_cli_" + std::to_string(::getpid()));
  fs::remove_all(base);
  fs::create_directories(base);
  calibration::Dataset d = calibration::load_dataset(std::string(GRANEVO_SOURCE_DIR) + "/examples/datasets/trimer_hidden_friction");
  d.experiments.resize(2);  // 40 and 100 kPa
  const fs::path data = base / "data";
  calibration::write_dataset(data, d);

  // 1. The serial reference (2 threads).
  const auto serial = testing::run_cli(diagnose_args(data, base / "serial"));
  INFO(serial.err);
  REQUIRE(serial.exit_code == 0);
  const json reference = io::read_json(base / "serial" / "diagnosis.json");
  const auto reference_runs = runs_by_id(base / "serial" / "runs.jsonl");
  CHECK(reference["engine"]["runs"] == reference_runs.size());
  CHECK(io::read_json(base / "serial" / "command.json")["command"] == "diagnose");

  // 2. The same under mpirun (rank 0 schedules, ranks 1-2 run), killed with SIGKILL - mpirun,
  //    every rank and their workers at once - when half of the runs are on disk.
  const fs::path job = base / "mpi";
  const pid_t child = ::fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    ::setpgid(0, 0);  // its own process group: the whole MPI job is killed as one
    std::string command = "exec " + kMpirun + " " + testing::shell_quote(GRANEVO_CLI_PATH);
    for (const auto& a : diagnose_args(data, job)) command += " " + testing::shell_quote(a);
    command += " >/dev/null 2>" + testing::shell_quote((base / "mpi.err").string());
    ::execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ::setpgid(child, child);
  const std::size_t kill_at = reference_runs.size() / 2;
  std::size_t seen = 0;
  for (int i = 0; i < 6000 && seen < kill_at; ++i) {  // at most 10 min
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    seen = runs::read_ledger(job / "runs.jsonl").size();
  }
  REQUIRE(::kill(-child, SIGKILL) == 0);
  int status = 0;
  REQUIRE(::waitpid(child, &status, 0) == child);
  // mpirun is reaped, but a rank of its group may still be dying, and Open MPI may have put
  // its ranks in process groups of their own (a batch system kills them too): kill every
  // process of the job (each has the job's folder among its arguments) and read the ledger
  // only when none is left, or a run a rank appends in that moment counts as neither killed
  // nor resumed (seen once in CI: 29 runs resumed of 30 missing).
  for (int i = 0; i < 400; ++i) {
    const auto left = processes_with(job.string());
    if (left.empty() && ::kill(-child, 0) != 0) break;
    for (pid_t p : left) ::kill(p, SIGKILL);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  CHECK(processes_with(job.string()).empty());
  const auto first = runs_by_id(job / "runs.jsonl");
  INFO(first.size() << " runs on disk when killed");
  CHECK(first.size() >= kill_at);
  CHECK(first.size() < reference_runs.size());
  CHECK_FALSE(fs::exists(job / "diagnosis.json"));
  std::set<int> workers;
  for (const auto& [id, r] : first) workers.insert(r["worker"].get<int>());
  CHECK(workers == std::set<int>{1, 2});  // both running ranks ran some

  // 3. `mpirun -np 3 granevo resume DIR`: the uninterrupted serial diagnosis, each run once.
  const auto resumed = testing::run_cli({"resume", job.string()}, kMpirun + " ");
  INFO(resumed.err);
  REQUIRE(resumed.exit_code == 0);
  CHECK(physics(io::read_json(job / "diagnosis.json"), job.string()) == physics(reference, (base / "serial").string()));
  const auto all = runs_by_id(job / "runs.jsonl");
  CHECK(all.size() == reference_runs.size());
  int second_session = 0;
  for (const auto& [id, r] : all) {
    REQUIRE(reference_runs.count(id));
    CHECK(r["value"]["curve"] == reference_runs.at(id)["value"]["curve"]);  // bit-identical curves
    second_session += r["session"] == 2;
  }
  CHECK(second_session == static_cast<int>(reference_runs.size() - first.size()));  // nothing finished ran again
  fs::remove_all(base);
}

TEST_CASE("granevo resume DIR re-runs the command saved in DIR/command.json, campaigns stay campaigns", "[unit][calibration]") {
  const fs::path dir = fs::temp_directory_path() / ("granevo_resume_cli_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "a");
  // The saved command runs from its saved folder: a relative dataset path resolves there.
  io::write_json(dir / "a" / "command.json", {{"format", "granevo.command"},
                                               {"command", "compare"},
                                               {"arguments", {"compare", "no/such/dataset", "--out", (dir / "a").string()}},
                                               {"cwd", dir.string()}});
  auto r = testing::run_cli({"resume", (dir / "a").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("DATASET: must be a dataset folder, got 'no/such/dataset'"));
  io::write_json(dir / "a" / "command.json", {{"format", "granevo.command"}, {"arguments", json::array()}});
  r = testing::run_cli({"resume", (dir / "a").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("command.json: arguments: must be the saved command line"));
  io::write_json(dir / "a" / "command.json", {{"format", "granevo.command"},
                                               {"arguments", {"compare", "x", "--out", "y"}},
                                               {"cwd", (dir / "gone").string()}});
  r = testing::run_cli({"resume", (dir / "a").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("cwd: cannot change to the folder the command was started in"));
  // No saved command: the campaign resume answers.
  fs::create_directories(dir / "b");
  r = testing::run_cli({"resume", (dir / "b").string()});
  CHECK(r.exit_code != 0);
  CHECK_THAT(r.err, Catch::Contains("holds no campaign"));
  fs::remove_all(dir);
}

TEST_CASE("granevo resume of a copied folder writes into the copy, not the original", "[calibration][dem]") {
  // The saved command names the folder it was first run in (--out); a copy resumed elsewhere
  // (another machine, or to try other verdict rules on the same finished runs) must neither
  // read nor write the original. --estimate writes plan.json and exits: nothing runs.
  const fs::path dir = fs::temp_directory_path() / ("granevo_resume_copy_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const fs::path original = dir / "original", copy = dir / "copy";
  fs::create_directories(copy);
  const std::string data = std::string(GRANEVO_SOURCE_DIR) + "/examples/datasets/trimer_hidden_friction";
  io::write_json(copy / "command.json", {{"format", "granevo.command"},
                                         {"command", "diagnose"},
                                         {"arguments", {"diagnose", data, "--out", original.string(), "--estimate", "--seeds", "2"}},
                                         {"cwd", dir.string()}});
  const auto r = testing::run_cli({"resume", copy.string(), "--quiet"});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(fs::exists(copy / "plan.json"));
  CHECK_FALSE(fs::exists(original));
  CHECK(io::read_json(copy / "plan.json")["runs"].get<int>() > 0);
  fs::remove_all(dir);
}

