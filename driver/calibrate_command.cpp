// `granevo calibrate DATASET [--model MODEL.json] --add EFFECT --out DIR`: add effects to the
// model, fit their parameters and show the error falling (report.md table, history.csv,
// calibration.png), writing the updated model (model.json) for the next `compare --model`.
#include <iostream>

#include "calibration_cli.hpp"
#include "commands.hpp"
#include "granevo/calibration/report.hpp"
#include "granevo/error.hpp"
#include "granevo/io/files.hpp"

namespace granevo::driver {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

int run_calibrate(const CalibrationArgs& a) {
  if (a.add.empty()) throw InputError("--add", "name at least one effect to add", "none");
  if (a.budget < 1) throw InputError("--budget", "must be >= 1 (evaluations)", std::to_string(a.budget));
  const calibration::Minimiser minimiser = make_cli_minimiser(a);
  CalibrationSession s = open_session(a, "calibrate");
  std::vector<calibration::EffectDescription> effects;
  for (const auto& name : a.add) {
    if (!s.bound_library.contains(name)) {
      std::string names;
      for (const auto& x : s.bound_library.names()) names += (names.empty() ? "" : ", ") + x;
      throw InputError("--add", "must name an effect of the library (" + names + ")", "'" + name + "'");
    }
    effects.push_back(s.bound_library.get(name));
  }
  const calibration::ParameterSpace space(effects);
  calibration::CalibrationOptions o;
  o.evaluation = s.evaluation;
  o.budget = a.budget;
  o.on_step = [&](const std::string& names, const calibration::CalibrationStep& step) {
    auto misfit = [](double v) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.1f", v);
      return std::string(buf);
    };
    std::string values;
    for (std::size_t i = 0; i < step.values.size(); ++i) {
      char buf[64];
      std::snprintf(buf, sizeof buf, "%.4g", step.values[i]);
      values += (values.empty() ? "" : ", ") + space.names()[i] + " = " + buf;
    }
    progress(a, "calibrate", names + " evaluation " + std::to_string(step.evaluation) + " (batch " +
                                 std::to_string(step.batch) + "): " + values + " -> " +
                                 (step.ok ? "stress error " + percent(step.stress_rmse_rel) + ", -2 ln L " +
                                                misfit(step.misfit) + " (best so far by -2 ln L: " +
                                                misfit(step.best_misfit) + ", error " + percent(step.best_stress_rmse_rel) + ")"
                                          : "failed: " + step.message));
  };
  progress(a, "calibrate", "dataset " + s.dataset.name + ": " + std::to_string(s.dataset.experiments.size()) +
                               " experiments x " + std::to_string(s.seeds.size()) + " seeds; base model: " +
                               calibration::describe_model(s.model) + "; budget " + std::to_string(a.budget));
  progress(a, "calibrate", "base model ...");
  const calibration::CalibrationResult r =
      calibration::calibrate(*s.simulator, s.dataset, s.model, effects, minimiser, o);
  json j = calibration::to_json(r);
  add_run_inputs(j, s, a, "budget");
  io::write_json(s.out / "calibration.json", j);
  io::write_text(s.out / "history.csv", calibration::history_csv(r));
  io::write_text(s.out / "report.md", calibration::calibration_report(s.dataset, r));
  if (!r.ok) {
    std::cout << "status: failed\nmessage: " << r.message << "\n";
    return 1;
  }
  io::write_json(s.out / "model.json", calibration::to_json(r.model));
  io::write_json(s.out / "overlay.json",
                 calibration::overlay_json(s.dataset, {{"before", &r.before}, {"after calibration", &r.after}}));
  if (!a.no_plot) {
    for (const auto& [kind, input, file] :
         {std::tuple<std::string, std::string, std::string>{"history", "calibration.json", "calibration.png"},
          {"overlay", "overlay.json", "overlay.png"}}) {
      const std::string warning = plot(kind, s.out / input, s.out / file);
      if (!warning.empty()) std::cerr << "granevo: warning: " << warning << "\n";
    }
  }
  std::cout << "stress error: " << percent(r.before.comparison.stress_rmse_rel) << " -> " << percent(r.after.comparison.stress_rmse_rel)
            << " (-2 ln L " << r.before.comparison.misfit.neg2_log_likelihood << " -> "
            << r.after.comparison.misfit.neg2_log_likelihood << ")\n";
  for (std::size_t i = 0; i < r.parameter_names.size(); ++i)
    std::cout << "  " << r.parameter_names[i] << " = " << r.best_values[i] << "\n";
  std::cout << "engine time: " << r.core_seconds / 3600.0 << " core-hours (" << r.evaluations << " evaluations)\n";
  std::cout << "updated model: " << (s.out / "model.json").string() << " (use it with: granevo compare " << a.dataset
            << " --model " << (s.out / "model.json").string() << " --out DIR)\n";
  return 0;
}

}  // namespace

void add_calibrate_command(CLI::App& app) {
  auto a = std::make_shared<CalibrationArgs>();
  a->budget = 12;
  CLI::App* cmd = app.add_subcommand("calibrate", "Add effects to a model, fit them to measurements and watch the error fall");
  add_common_options(cmd, *a);
  cmd->add_option("--add", a->add, "Effect to add and fit (repeatable; several are fitted together by CMA-ES)")->required();
  cmd->add_option("--budget", a->budget, "Evaluations (default 12)");
  cmd->add_option("--minimiser", a->minimiser, "auto (1-D search for one parameter, CMA-ES for more), cmaes or line");
  cmd->callback([a] {
    const int code = run_calibration_command(*a, [&] { return run_calibrate(*a); });
    if (code != 0) throw CLI::RuntimeError(code);
  });
}

}  // namespace granevo::driver
