// `granevo compare DATASET [--model MODEL.json] --out DIR`: simulate every experiment with the
// model and report where it fails (comparison.json, report.md, overlay.png, residuals.png).
#include <algorithm>
#include <cstdio>
#include <iostream>

#include "calibration_cli.hpp"
#include "commands.hpp"
#include "granevo/calibration/locate.hpp"
#include "granevo/calibration/preparation.hpp"
#include "granevo/error.hpp"
#include "granevo/calibration/report.hpp"
#include "granevo/io/files.hpp"

namespace granevo::driver {

namespace fs = std::filesystem;

namespace {

std::string fixed3(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f", v);
  return buf;
}

std::string fixed1(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", v);
  return buf;
}

struct CompareArgs {
  bool match_packing = false;
};

int run_compare(const CalibrationArgs& a, const CompareArgs& c_args) {
  CalibrationSession s = open_session(a, "compare", true);
  if (c_args.match_packing) {
    bool any = false;
    for (const auto& e : s.dataset.experiments) any = any || e.initial_density.has_value();
    if (!any)
      throw InputError("--match-packing", "needs experiments with initial_packing_fraction (or initial_void_ratio) in the manifest",
                       "none in " + a.dataset);
    s.model = calibration::with_matched_preparation(s.model);
  }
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
  // The initial state first: a preparation difference explains errors a missing effect would.
  if (!c.preparation.statement.empty()) {
    std::cout << c.preparation.statement << "\n";
  } else {
    double lo = 1.0, hi = 0.0;
    for (const auto& e : c.experiments)
      if (e.packing.simulated.n) lo = std::min(lo, e.packing.simulated.mean), hi = std::max(hi, e.packing.simulated.mean);
    if (hi > 0.0)
      std::cout << "initial packing fraction not measured (simulated " << fixed3(lo) << "-" << fixed3(hi)
                << "): give initial_packing_fraction in the manifest to check the sample preparation (docs/calibration.md 5a)\n";
  }
  for (std::size_t i = 0; i < ev.preparation.size() && i < s.dataset.experiments.size(); ++i) {
    const auto& o = ev.preparation[i];
    if (!o || o->method != "matched") continue;
    std::cout << "  prepared " << s.dataset.experiments[i].id << ": packing friction " << o->packing_friction << " for phi "
              << fixed3(o->target.value_or(0.0)) << " (" << o->search.status
              << (o->search.new_probes ? ", " + std::to_string(o->search.new_probes) + " probes" : std::string(", known")) << ")\n";
  }
  std::cout << "overall stress error: " << percent(c.stress_rmse_rel) << " of the RMS measured deviator (chi2 " << c.misfit.chi2
            << " over " << c.misfit.n_bins << " bins, p = " << c.misfit.p_value << ")\n";
  for (const auto& e : c.experiments) {
    std::cout << "  " << e.id << ": stress " << percent(e.stress_rmse_rel) << ", modulus "
              << (e.modulus.rel_error ? percent(*e.modulus.rel_error) : "-") << ", peak "
              << (e.peak.rel_error ? percent(*e.peak.rel_error) : "-");
    for (const auto& cy : e.cycles)
      std::cout << ", unload-reload " << (cy.compared() ? percent(*cy.modulus.rel_error) : "not compared")
                << (cy.modulus.z ? " (z " + fixed1(*cy.modulus.z) + ")" : std::string());
    if (e.packing.measured && e.packing.simulated.n)
      std::cout << ", phi " << fixed3(e.packing.simulated.mean) << " vs " << fixed3(*e.packing.measured)
                << (e.packing.differs ? " (differs)" : "");
    std::cout << (e.misfit.p_value < 0.01 ? "  (beyond noise)" : "") << "\n";
  }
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
  auto c = std::make_shared<CompareArgs>();
  cmd->add_flag("--match-packing", c->match_packing,
                "Prepare the simulated packings to each experiment's measured initial packing fraction (the model's "
                "preparation.target_packing_fraction = \"measured\"; docs/calibration.md, sample preparation)");
  cmd->callback([a, c] {
    const int code = run_calibration_command(*a, [&] { return run_compare(*a, *c); });
    if (code != 0) throw CLI::RuntimeError(code);
  });
}

}  // namespace granevo::driver
