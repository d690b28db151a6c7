#include "calibration_cli.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>

#include "granevo/calibration/effect_fragment.hpp"
#include "granevo/dem/triaxial.hpp"
#include "granevo/error.hpp"
#include "granevo/io/data_paths.hpp"
#include "granevo/io/files.hpp"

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

void progress(const CalibrationArgs& a, const std::string& tag, const std::string& text) {
  if (!a.quiet) std::cerr << "[" << tag << "] " << text << std::endl;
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
  s.seeds = dem::replicate_seeds(a.seed, a.seeds);

  calibration::LiggghtsSimulatorOptions so;
  so.work_dir = fs::absolute(s.out / "runs");
  so.jobs = a.jobs;
  so.keep_runs = a.keep_runs;
  so.timeout_s = a.timeout;
  const bool verbose = (a.verbose || every_run) && !a.quiet;
  so.on_run = [verbose, tag](const calibration::RunReport& r) {
    if (!verbose && r.ok) return;
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.1f s", r.wall_seconds);
    std::cerr << "[" << tag << "]   run " << r.done << "/" << r.total << ": " << r.experiment << " seed " << r.seed << " "
              << (r.cached ? "cached" : r.ok ? std::string("ok (") + buf + ")" : "FAILED: " + r.message) << std::endl;
  };
  s.simulator = std::make_unique<calibration::LiggghtsSimulator>(s.library, so);
  // Every experiment must be runnable under the model: one clear error otherwise.
  for (const auto& e : s.dataset.experiments) {
    try {
      dem::check_triaxial_input(calibration::LiggghtsSimulator::particle_for(e), s.simulator->protocol_for(e, s.model));
    } catch (const InputError& ex) {
      throw InputError("experiment " + e.id + " (" + a.dataset + "): " + ex.what());
    }
  }
  s.evaluation.seeds = s.seeds;
  s.evaluation.comparison.misfit.measured_sample_variance_factor = a.measured_sample_factor;
  fs::create_directories(s.out);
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
