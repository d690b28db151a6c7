#pragma once
// What `granevo compare`, `diagnose` and `calibrate` share: their common options, loading
// the dataset, the effect library and the model (each bad input one clear error), the
// LIGGGHTS simulator on the run service (threads or MPI ranks, the resumable ledger
// OUT/runs.jsonl, OUT/command.json for `granevo resume OUT`) with progress lines, and the plots.
#include <CLI/CLI.hpp>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "granevo/calibration/dataset.hpp"
#include "granevo/calibration/diagnosis.hpp"
#include "granevo/calibration/effect.hpp"
#include "granevo/calibration/liggghts_simulator.hpp"
#include "granevo/calibration/minimiser.hpp"
#include "granevo/runs/run_service.hpp"

namespace granevo::driver {

struct CalibrationArgs {
  std::string dataset;
  std::string model;
  std::string out;
  int seeds = 4;
  std::uint64_t seed = 1;
  int jobs = 2;
  std::vector<std::string> effects_dirs;
  double measured_sample_factor = 1.0;
  double timeout = 1800.0;
  bool keep_runs = false;
  bool no_plot = false;
  bool quiet = false;
  bool verbose = false;
  // diagnose / calibrate
  std::vector<std::string> candidates;
  std::vector<std::string> add;
  int budget = 8;
  int validation_seeds = -1;  ///< -1: as many as --seeds; 0: none
  std::string minimiser = "auto";
  std::string criterion = "bic";
  // diagnose: the strategy and its staged screening design
  std::string strategy = "staged";
  bool estimate = false;
  bool json = false;
  // The staged strategy's defaults are the library's (calibration::StagedOptions).
  double screen_fraction = calibration::StagedOptions{}.screening.particle_fraction;
  int screen_seeds = calibration::StagedOptions{}.screening.seeds;
  int screen_points = calibration::StagedOptions{}.screening.points;
  bool no_subset = false;
  int refinements = calibration::StagedOptions{}.refinements;
  int max_refined = calibration::StagedOptions{}.max_refined;
  int max_pairs = calibration::StagedOptions{}.max_pairs;
  bool no_pairs = false;
  bool no_preparation_candidate = false;  ///< diagnose: do not add packing_friction where phi is not measured
  /// Set by run_calibration_command: threads (--jobs) or the MPI ranks.
  runs::Scheduler* scheduler = nullptr;
};

/// --model, --out, --seeds, --seed, --jobs, --effects, --measured-sample-factor, --timeout,
/// --keep-runs, --no-plot, --quiet, --verbose and the DATASET argument.
void add_common_options(CLI::App* cmd, CalibrationArgs& a);

/// Everything a command needs, loaded and checked.
struct CalibrationSession {
  std::filesystem::path out;
  calibration::Dataset dataset;
  calibration::EffectLibrary library;        ///< built-ins + --effects folders
  calibration::EffectLibrary bound_library;  ///< defaults bound to the model's protocol
  calibration::ModelSpec model;              ///< completed
  std::vector<std::uint64_t> seeds;
  /// Every run of the command goes through it: OUT/runs.jsonl, progress (set the stage and
  /// planned runs with service->progress()), counters.
  std::shared_ptr<runs::RunService> service;
  std::unique_ptr<calibration::LiggghtsSimulator> simulator;
  calibration::EvaluationOptions evaluation;
};

/// Runs a calibration command (`body`, which calls open_session) on the run service's
/// scheduler: --jobs threads, or under mpirun the MPI ranks (rank 0 runs the command and
/// schedules, ranks 1..P-1 run its LIGGGHTS runs). Returns body's exit code (0 on serving ranks).
[[nodiscard]] int run_calibration_command(CalibrationArgs& a, const std::function<int()>& body);

/// Loads and checks every input (throws InputError / DatasetError naming the problem) and
/// checks that every experiment can be run under the model. `tag` prefixes progress lines;
/// `every_run`: a line per finished simulation (else only failed ones, or all with --verbose).
[[nodiscard]] CalibrationSession open_session(const CalibrationArgs& a, const std::string& tag, bool every_run = false);

/// What every result file of calibrate / diagnose records about its inputs: dataset, base
/// model, seeds, minimiser and the budget under `budget_key`, merged into `result`.
void add_run_inputs(nlohmann::json& result, const CalibrationSession& s, const CalibrationArgs& a,
                    const std::string& budget_key);

/// Progress line on stderr unless quiet: "[tag] text".
void progress(const CalibrationArgs& a, const std::string& tag, const std::string& text);

/// Runs scripts/plot/calibration.py KIND INPUT OUTPUT (Debian /usr/bin/python3 + matplotlib);
/// returns "" or a warning.
[[nodiscard]] std::string plot(const std::string& kind, const std::filesystem::path& input, const std::filesystem::path& output);

[[nodiscard]] calibration::Minimiser make_cli_minimiser(const CalibrationArgs& a);

/// "12.3 %"
[[nodiscard]] std::string percent(double v);

}  // namespace granevo::driver
