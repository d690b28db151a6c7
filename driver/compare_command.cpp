// `granevo compare DATASET [--model MODEL.json] --out DIR`: simulate every experiment with the
// model and report where it fails (comparison.json, report.md, overlay.png, residuals.png).
#include <iostream>

#include "calibration_cli.hpp"
#include "commands.hpp"
#include "granevo/calibration/locate.hpp"
#include "granevo/calibration/report.hpp"
#include "granevo/io/files.hpp"

namespace granevo::driver {

namespace fs = std::filesystem;

namespace {

int run_compare(const CalibrationArgs& a) {
  CalibrationSession s = open_session(a, "compare", true);
  progress(a, "compare", "dataset " + s.dataset.name + ": " + std::to_string(s.dataset.experiments.size()) +
                             " experiments x " + std::to_string(s.seeds.size()) + " seeds; model: " +
                             calibration::describe_model(s.model));
  const calibration::ModelEvaluation ev = calibration::evaluate_model(*s.simulator, s.dataset, s.model, s.evaluation);
  calibration::FailureReport failures;
  if (ev.ok) failures = calibration::locate_failures(ev.comparison, calibration::experiment_features(s.dataset));
  io::write_json(s.out / "comparison.json", calibration::comparison_json(s.dataset, s.model, ev, failures, s.seeds));
  io::write_json(s.out / "model.json", calibration::to_json(s.model));
  io::write_text(s.out / "report.md", calibration::comparison_report(s.dataset, s.model, ev, failures));
  if (!ev.ok) {
    std::cout << "status: failed\nmessage: " << ev.message << "\n";
    return 1;
  }
  io::write_json(s.out / "overlay.json", calibration::overlay_json(s.dataset, {{"model", &ev}}, &failures));
  if (!a.no_plot) {
    for (const auto& [kind, file] : {std::pair<std::string, std::string>{"overlay", "overlay.png"}, {"residuals", "residuals.png"}}) {
      const std::string warning = plot(kind, s.out / "overlay.json", s.out / file);
      if (!warning.empty()) std::cerr << "granevo: warning: " << warning << "\n";
    }
  }
  const auto& c = ev.comparison;
  std::cout << "overall stress error: " << percent(c.stress_rmse_rel) << " of the RMS measured deviator (chi2 " << c.misfit.chi2
            << " over " << c.misfit.n_bins << " bins, p = " << c.misfit.p_value << ")\n";
  for (const auto& e : c.experiments)
    std::cout << "  " << e.id << ": stress " << percent(e.stress_rmse_rel) << ", modulus "
              << (e.modulus.rel_error ? percent(*e.modulus.rel_error) : "-") << ", peak "
              << (e.peak.rel_error ? percent(*e.peak.rel_error) : "-") << (e.misfit.p_value < 0.01 ? "  (beyond noise)" : "")
              << "\n";
  if (!failures.statements.empty()) {
    std::cout << "where the model fails:\n";
    for (const auto& st : failures.statements) std::cout << "  - " << st << "\n";
  } else {
    std::cout << "no significant trend with pressure, shape or strain level\n";
  }
  std::cout << "engine time: " << ev.core_seconds / 3600.0 << " core-hours\n";
  std::cout << "outputs in " << s.out.string() << " (comparison.json, report.md, overlay.png, residuals.png)\n";
  return 0;
}

}  // namespace

void add_compare_command(CLI::App& app) {
  auto a = std::make_shared<CalibrationArgs>();
  CLI::App* cmd = app.add_subcommand("compare", "Compare a model with measured triaxial curves and show where it fails");
  add_common_options(cmd, *a);
  cmd->callback([a] {
    const int code = run_calibration_command(*a, [&] { return run_compare(*a); });
    if (code != 0) throw CLI::RuntimeError(code);
  });
}

}  // namespace granevo::driver
