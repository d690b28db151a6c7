#include "calibration_cli.hpp"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>

#include <chrono>
#include <mutex>

#include "commands.hpp"
#include "granevo/calibration/effect_fragment.hpp"
#include "granevo/dem/triaxial.hpp"
#include "granevo/error.hpp"
#include "granevo/io/data_paths.hpp"
#include "granevo/io/files.hpp"
#include "granevo/runs/cost_model.hpp"
#include "granevo/runs/mpi.hpp"
#include "granevo/runs/triaxial_job.hpp"
#include "granevo/seeds.hpp"

namespace granevo::driver {

namespace fs = std::filesystem;
using nlohmann::json;

void add_common_options(CLI::App* cmd, CalibrationArgs& a) {
  cmd->add_option("dataset", a.dataset, "Dataset folder (manifest.json + one CSV per experiment; docs/calibration.md)")
      ->required();
  cmd->add_option("--model", a.model, "Model JSON {\"protocol\": {...}, \"effects\": [...]} (default: the triaxial defaults)");
  cmd->add_option("--out", a.out, "Output folder")->required();
  cmd->add_option("--seeds", a.seeds, "Replicate packings per experiment (default 4; the same seeds for every model)");
  cmd->add_option("--seed", a.seed, "First seed (default 1; replicates use seed, seed+1, ...)");
  cmd->add_option("--jobs", a.jobs, "Concurrent simulations (default 2)");
  cmd->add_option("--effects", a.effects_dirs, "A folder of your own effects (JSON + fragment; repeatable)");
  cmd->add_option("--measured-sample-factor", a.measured_sample_factor,
                  "Variance of the measured sample's own packing scatter in units of one simulated packing's "
                  "(1: a sample like one simulated packing; N_sim/N_lab for a larger lab sample; 1/M for the mean of M "
                  "tests; default 1)");
  cmd->add_option("--timeout", a.timeout, "Wall-clock limit per simulation in s (default 1800; 0 = none)");
  cmd->add_flag("--keep-runs", a.keep_runs, "Keep every run folder (deck, log, curve) under OUT/runs");
  cmd->add_flag("--no-plot", a.no_plot, "Do not write PNG plots");
  cmd->add_flag("--quiet", a.quiet, "No progress lines");
  cmd->add_flag("--verbose", a.verbose, "A progress line for every simulation");
}

void add_run_inputs(nlohmann::json& result, const CalibrationSession& s, const CalibrationArgs& a,
                    const std::string& budget_key) {
  result["dataset"] = s.dataset.name;
  result["base_model"] = calibration::to_json(s.model);
  result["seeds"] = s.seeds;
  result[budget_key] = a.budget;
  result["minimiser"] = a.minimiser;
}

namespace {

// The live progress line (a terminal: redrawn at most 10 times a second; otherwise a plain
// line every 30 s) and the ordinary progress lines share stderr: a line first clears it.
struct LiveLine {
  std::mutex mutex;
  bool tty = ::isatty(STDERR_FILENO) != 0;
  bool shown = false;
  std::chrono::steady_clock::time_point last{};
  void clear() {
    if (shown) std::cerr << "\r\033[K";
    shown = false;
  }
};
LiveLine& live_line() {
  static LiveLine l;
  return l;
}

}  // namespace

void progress(const CalibrationArgs& a, const std::string& tag, const std::string& text) {
  if (a.quiet) return;
  LiveLine& l = live_line();
  std::lock_guard<std::mutex> lock(l.mutex);
  l.clear();
  std::cerr << "[" << tag << "] " << text << std::endl;
}

int run_calibration_command(CalibrationArgs& a, const std::function<int()>& body) {
  const runs::TriaxialExecutor executor;  // what the serving ranks run
  return runs::mpi::run_distributed(a.jobs, executor, [&](runs::Scheduler& scheduler) {
    a.scheduler = &scheduler;
    if (runs::mpi::launched_under_mpirun() && !a.quiet)
      std::cerr << "granevo: MPI batch job, " << scheduler.name() << "\n";
    const int code = body();
    LiveLine& l = live_line();
    std::lock_guard<std::mutex> lock(l.mutex);
    l.clear();
    return code;
  });
}

std::string percent(double v) {
  if (!std::isfinite(v)) return "-";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f %%", 100.0 * v);
  return buf;
}

CalibrationSession open_session(const CalibrationArgs& a, const std::string& tag, bool every_run) {
  if (a.seeds < 2) throw InputError("--seeds", "must be >= 2 (the seed noise must be estimable)", std::to_string(a.seeds));
  if (a.jobs < 1) throw InputError("--jobs", "must be >= 1", std::to_string(a.jobs));
  if (!(a.measured_sample_factor >= 0.0) || !std::isfinite(a.measured_sample_factor))
    throw InputError("--measured-sample-factor", "must be finite and >= 0", to_message(a.measured_sample_factor));
  if (!(a.timeout >= 0.0)) throw InputError("--timeout", "must be >= 0", to_message(a.timeout));
  if (!fs::is_directory(a.dataset)) throw InputError("DATASET", "must be a dataset folder", "'" + a.dataset + "'");
  for (const auto& d : a.effects_dirs)
    if (!fs::is_directory(d)) throw InputError("--effects", "must be a folder of effect descriptions", "'" + d + "'");

  CalibrationSession s;
  s.out = a.out;
  s.dataset = calibration::load_dataset(a.dataset);
  std::vector<fs::path> user(a.effects_dirs.begin(), a.effects_dirs.end());
  s.library = calibration::load_effect_library(user);

  json model_json = json::object();
  std::string where = "model";
  if (!a.model.empty()) {
    if (!fs::is_regular_file(a.model)) throw InputError("--model", "must be a model JSON file", "'" + a.model + "'");
    model_json = io::read_json(a.model);
    where = a.model;
  }
  calibration::ModelSpec model = calibration::model_from_json(model_json, where);
  const json full = dem::TriaxialProtocol::from_json(model.protocol, where + ".protocol").to_json();
  s.bound_library = calibration::bind_protocol_defaults(s.library, full);
  s.model = calibration::complete_model(model, s.bound_library, where);
  s.seeds = seeds::replicates(a.seed, a.seeds);

  // Every experiment must be runnable under the model: one clear error otherwise, before the
  // output folder is made.
  {
    calibration::LiggghtsSimulatorOptions co;
    co.work_dir = fs::absolute(s.out / "runs");
    co.jobs = 1;
    const calibration::LiggghtsSimulator checker(s.library, co);
    for (const auto& e : s.dataset.experiments) {
      try {
        dem::check_triaxial_input(calibration::LiggghtsSimulator::particle_for(e), checker.protocol_for(e, s.model));
      } catch (const InputError& ex) {
        throw InputError("experiment " + e.id + " (" + a.dataset + "): " + ex.what());
      }
    }
  }

  // The run service: the scheduler of run_calibration_command (or --jobs threads) and the
  // ledger OUT/runs.jsonl, where every finished run is kept the moment it ends.
  if (!a.scheduler) throw std::logic_error("open_session outside run_calibration_command");
  fs::create_directories(s.out);
  runs::RunServiceOptions ro;
  ro.ledger = s.out / "runs.jsonl";
  s.service = std::make_shared<runs::RunService>(*a.scheduler, ro);
  if (s.service->ledger_runs_at_open() > 0)
    progress(a, tag, "reusing " + std::to_string(s.service->ledger_runs_at_open()) + " finished runs from " +
                         ro.ledger.string() + (s.service->repaired_bytes() > 0 ? " (a torn last line was dropped)" : ""));
  if (!a.quiet)
    s.service->progress().set_on_update([tag](const runs::RunProgress::Snapshot& p) {
      LiveLine& l = live_line();
      std::lock_guard<std::mutex> lock(l.mutex);
      const auto now = std::chrono::steady_clock::now();
      if (now - l.last < (l.tty ? std::chrono::milliseconds(100) : std::chrono::milliseconds(30000))) return;
      l.last = now;
      if (l.tty) {
        std::cerr << "\r\033[K[" << tag << "] " << p.line() << std::flush;
        l.shown = true;
      } else {
        std::cerr << "[" << tag << "] " << p.line() << std::endl;
      }
    });

  calibration::LiggghtsSimulatorOptions so;
  so.work_dir = fs::absolute(s.out / "runs");
  so.jobs = a.jobs;
  so.keep_runs = a.keep_runs;
  so.timeout_s = a.timeout;
  so.service = s.service;
  // The cost model behind the ETA and the run plan: this machine's figures (measured once by
  // a short calibration run, then cached: `granevo bench machine`), corrected by every run.
  runs::MachineFigures machine;
  try {
    const bool cached = fs::exists(runs::machine_cache_path());
    if (!cached) progress(a, tag, "measuring this machine's cost per sphere-step once (a few core-seconds; cached in " +
                                      runs::machine_cache_path().string() + ")");
    machine = runs::machine_figures(true);
  } catch (const std::exception& e) {
    progress(a, tag, std::string("cost figures: the defaults (") + e.what() + ")");
  }
  so.cost_model = std::make_shared<runs::CostModel>(machine);
  const bool verbose = (a.verbose || every_run) && !a.quiet;
  so.on_run = [verbose, tag](const calibration::RunReport& r) {
    if (!verbose && r.ok) return;
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.1f s", r.wall_seconds);
    LiveLine& l = live_line();
    std::lock_guard<std::mutex> lock(l.mutex);
    l.clear();
    std::cerr << "[" << tag << "]   run " << r.done << "/" << r.total << ": " << r.experiment << " seed " << r.seed
              << (r.replacement > 0 ? " (replacement " + std::to_string(r.replacement) + ")" : "") << " "
              << (r.resumed ? "resumed" : r.cached ? "cached" : r.ok ? std::string("ok (") + buf + ")" : "FAILED: " + r.message)
              << std::endl;
  };
  s.simulator = std::make_unique<calibration::LiggghtsSimulator>(s.library, so);
  s.evaluation.seeds = s.seeds;
  s.evaluation.comparison.misfit.measured_sample_variance_factor = a.measured_sample_factor;
  // What `granevo resume OUT` re-runs: the command line and the folder it was given in.
  const auto& line = command_line();
  if (!line.empty())
    io::write_json(s.out / "command.json", {{"format", "granevo.command"},
                                            {"command", line.front()},
                                            {"arguments", line},
                                            {"cwd", fs::current_path().string()},
                                            {"note", "granevo resume " + s.out.string() + " re-runs this command; finished runs "
                                                     "come from runs.jsonl"}});
  return s;
}

std::string plot(const std::string& kind, const fs::path& input, const fs::path& output) {
  fs::path script;
  try {
    script = io::data_path("scripts/plot/calibration.py");
  } catch (const std::exception& e) {
    return std::string("plot skipped: ") + e.what();
  }
  const std::string python = "/usr/bin/python3";
  if (!fs::exists(python)) return "plot skipped: /usr/bin/python3 not found (apt-get install python3-matplotlib)";
  auto quote = [](const std::string& s) {
    std::string q = "'";
    for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return q + "'";
  };
  const fs::path log = output.parent_path() / (output.stem().string() + ".plot.log");
  const std::string command = python + " " + quote(script.string()) + " " + kind + " " + quote(input.string()) + " " +
                              quote(output.string()) + " >" + quote(log.string()) + " 2>&1";
  if (std::system(command.c_str()) != 0) return "plot " + output.filename().string() + " failed: see " + log.string();
  std::error_code ec;
  fs::remove(log, ec);
  return "";
}

calibration::Minimiser make_cli_minimiser(const CalibrationArgs& a) {
  calibration::MinimiserOptions o;
  o.kind = calibration::parse_minimiser_kind(a.minimiser, "--minimiser");
  return calibration::make_minimiser(o);
}

}  // namespace granevo::driver

namespace granevo::driver {

std::vector<std::string> saved_command_line(const std::string& dir, const std::vector<std::string>& extra) {
  const fs::path file = fs::path(dir) / "command.json";
  if (!fs::is_regular_file(file)) return {};
  const json j = io::read_json(file);
  if (j.value("format", "") != "granevo.command" || !j.contains("arguments") || !j["arguments"].is_array() ||
      j["arguments"].empty())
    throw InputError(file.string() + ": arguments: must be the saved command line (a non-empty list)");
  std::vector<std::string> line = j["arguments"].get<std::vector<std::string>>();
  // The folder resumed is the one given, not the one the command was first run in: a copy
  // (moved to another machine, or resumed to try other verdict rules on the same runs) must
  // not write into its original.
  const std::string here = fs::absolute(fs::path(dir)).lexically_normal().string();
  for (std::size_t i = 0; i < line.size(); ++i) {
    if (line[i] == "--out" && i + 1 < line.size()) line[i + 1] = here;
    else if (line[i].rfind("--out=", 0) == 0) line[i] = "--out=" + here;
  }
  const std::string cwd = j.value("cwd", "");
  if (!cwd.empty()) {
    std::error_code ec;
    fs::current_path(cwd, ec);
    if (ec) throw InputError(file.string() + ": cwd: cannot change to the folder the command was started in, '" + cwd +
                             "' (" + ec.message() + ")");
  }
  for (const auto& x : extra)  // e.g. --quiet: added unless the saved command has it
    if (std::find(line.begin(), line.end(), x) == line.end()) line.push_back(x);
  return line;
}

}  // namespace granevo::driver
