// `granevo diagnose DATASET [--model MODEL.json] --out DIR`: calibrate every candidate effect
// on top of the model, rank them with an information criterion and give the verdict
// (diagnosis.json, report.md, ranking.png, overlay.png, models/EFFECT.json).
#include <iostream>

#include "calibration_cli.hpp"
#include "commands.hpp"
#include "granevo/calibration/report.hpp"
#include "granevo/calibration/selection.hpp"
#include "granevo/dem/triaxial.hpp"
#include "granevo/error.hpp"
#include "granevo/io/files.hpp"

namespace granevo::driver {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string step_line(const calibration::ParameterSpace& space, const calibration::CalibrationStep& s) {
  std::string values;
  for (std::size_t i = 0; i < s.values.size() && i < space.entries().size(); ++i) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.4g", s.values[i]);
    values += (values.empty() ? "" : ", ") + space.entries()[i].parameter.name + " = " + buf;
  }
  char misfit[96];
  std::snprintf(misfit, sizeof misfit, "-2 ln L %.1f (best %.1f)", s.misfit, s.best_misfit);
  return "evaluation " + std::to_string(s.evaluation) + " (batch " + std::to_string(s.batch) + "): " +
         (values.empty() ? "switched on" : values) + " -> " +
         (s.ok ? "stress error " + percent(s.stress_rmse_rel) + ", " + misfit : "failed: " + s.message);
}

int run_diagnose(const CalibrationArgs& a) {
  if (a.budget < 1) throw InputError("--budget", "must be >= 1 (evaluations per candidate)", std::to_string(a.budget));
  const calibration::Minimiser minimiser = make_cli_minimiser(a);
  if (a.criterion != "bic" && a.criterion != "aicc") throw InputError("--criterion", "must be bic or aicc", "'" + a.criterion + "'");
  CalibrationSession s = open_session(a, "diagnose");
  std::vector<calibration::EffectDescription> candidates;
  if (a.candidates.empty()) {
    for (const auto& e : s.bound_library.effects())
      if (!s.model.find(e.name)) candidates.push_back(e);
  } else {
    for (const auto& name : a.candidates) {
      if (!s.bound_library.contains(name))
        throw InputError("--candidates", "must name effects of the library (" + [&] {
          std::string n;
          for (const auto& x : s.bound_library.names()) n += (n.empty() ? "" : ", ") + x;
          return n;
        }() + ")", "'" + name + "'");
      candidates.push_back(s.bound_library.get(name));
    }
  }
  if (candidates.empty()) throw InputError("--candidates", "leave no effect to test (all are in the model)", "none");

  calibration::DiagnosisOptions o;
  o.calibration.evaluation = s.evaluation;
  o.calibration.budget = a.budget;
  const int n_validation = a.validation_seeds < 0 ? a.seeds : a.validation_seeds;
  if (n_validation == 1) throw InputError("--validation-seeds", "must be 0 (none) or >= 2", "1");
  o.validation_seeds = dem::replicate_seeds(a.seed + static_cast<std::uint64_t>(a.seeds), n_validation);
  o.selection.criterion = calibration::parse_criterion(a.criterion == "bic" ? "BIC" : "AICc", "--criterion");
  std::string current;
  o.on_candidate = [&](const std::string& effect, int index, int total) {
    current = effect;
    s.service->progress().set_candidate(effect);
    progress(a, "diagnose", "candidate " + std::to_string(index) + "/" + std::to_string(total) + ": " + effect);
  };
  o.calibration.on_step = [&](const std::string& effects, const calibration::CalibrationStep& step) {
    const calibration::ParameterSpace space({s.bound_library.get(effects)});
    progress(a, "diagnose", "  " + effects + " " + step_line(space, step));
  };
  progress(a, "diagnose", "dataset " + s.dataset.name + ": " + std::to_string(s.dataset.experiments.size()) +
                              " experiments x " + std::to_string(s.seeds.size()) + " seeds, " +
                              std::to_string(candidates.size()) + " candidates x <= " + std::to_string(a.budget) +
                              " evaluations; base model: " + calibration::describe_model(s.model));
  progress(a, "diagnose", "base model ..." + std::string(o.validation_seeds.empty() ? "" : " (each candidate is fitted on seeds " +
      std::to_string(s.seeds.front()) + ".." + std::to_string(s.seeds.back()) + " and judged on held-out seeds " +
      std::to_string(o.validation_seeds.front()) + ".." + std::to_string(o.validation_seeds.back()) + ")"));
  const calibration::Diagnosis d =
      calibration::diagnose(*s.simulator, s.dataset, s.model, candidates, minimiser, o);

  json j = calibration::to_json(d);
  add_run_inputs(j, s, a, "budget_per_candidate");
  json names = json::array();
  for (const auto& c : candidates) names.push_back(c.name);
  j["candidates"] = names;
  const auto counters = s.simulator->counters();
  j["engine"] = {{"runs", counters.runs}, {"cache_hits", counters.cache_hits}, {"failures", counters.failures},
                 {"core_seconds", counters.core_seconds}, {"core_hours", counters.core_seconds / 3600.0},
                 {"replaced_replicates", calibration::replacements_json(s.simulator->replacements())}};
  io::write_json(s.out / "diagnosis.json", j);
  io::write_text(s.out / "report.md", calibration::diagnosis_report(s.dataset, s.model, d));
  if (!d.ok) {
    std::cout << "status: failed\nmessage: " << d.message << "\n";
    return 1;
  }
  fs::create_directories(s.out / "models");
  for (const auto& c : d.calibrations)
    if (c.ok && !c.effects.empty()) io::write_json(s.out / "models" / (c.effects.front() + ".json"), calibration::to_json(c.model));
  // Overlay: the base model and the top-ranked candidate.
  // (On the held-out seeds when there are any: those are the numbers the ranking used.)
  const bool held_out = !d.validation_seeds.empty();
  std::vector<calibration::OverlayModel> models{{"base model", held_out ? &d.validation_baseline : &d.baseline}};
  if (!d.selection.ranking.empty() && d.selection.ranking.front().ok)
    for (std::size_t i = 0; i < d.calibrations.size(); ++i) {
      const auto& c = d.calibrations[i];
      if (c.ok && !c.effects.empty() && c.effects.front() == d.selection.ranking.front().effect)
        models.push_back({"+ " + c.effects.front(), held_out ? &d.validations[i] : &c.after});
    }
  io::write_json(s.out / "overlay.json", calibration::overlay_json(s.dataset, models, &d.failures));
  if (!a.no_plot) {
    for (const auto& [kind, input, file] : {std::tuple<std::string, std::string, std::string>{"overlay", "overlay.json", "overlay.png"},
                                            {"ranking", "diagnosis.json", "ranking.png"}}) {
      const std::string warning = plot(kind, s.out / input, s.out / file);
      if (!warning.empty()) std::cerr << "granevo: warning: " << warning << "\n";
    }
  }
  const auto& sel = d.selection;
  std::cout << "verdict: " << sel.verdict.statement << "\n";
  std::cout << "ranking (" << calibration::criterion_name(sel.criterion) << ", delta > 0 beats the base model):\n";
  int rank = 0;
  for (const auto& r : sel.ranking) {
    std::cout << "  " << ++rank << ". " << r.effect << ": ";
    if (!r.ok) {
      std::cout << "failed (" << r.message << ")\n";
      continue;
    }
    for (const auto& [k, v] : r.parameters) std::cout << k << " = " << v << " ";
    std::cout << "stress error " << percent(r.error_before) << " -> " << percent(r.error_after);
    if (r.modulus_error_before && r.modulus_error_after)
      std::cout << ", modulus error " << percent(*r.modulus_error_before) << " -> " << percent(*r.modulus_error_after);
    std::cout << ", delta " << r.delta_criterion << "\n";
  }
  for (const auto& rec : sel.verdict.recommendations) std::cout << "to resolve: " << rec.measurement << ": " << rec.reason << "\n";
  std::cout << "engine time: " << counters.core_seconds / 3600.0 << " core-hours (" << counters.runs << " runs, "
            << counters.cache_hits << " cached)\n";
  std::cout << "outputs in " << s.out.string() << " (diagnosis.json, report.md, ranking.png, overlay.png, models/)\n";
  return 0;
}

}  // namespace

void add_diagnose_command(CLI::App& app) {
  auto a = std::make_shared<CalibrationArgs>();
  CLI::App* cmd = app.add_subcommand("diagnose", "Find which physical effect the model is missing: calibrate each candidate, rank, decide");
  add_common_options(cmd, *a);
  cmd->add_option("--candidates", a->candidates, "Effects to test (comma-separated; default: every effect not in the model)")
      ->delimiter(',');
  cmd->add_option("--budget", a->budget, "Evaluations per candidate (default 8)");
  cmd->add_option("--minimiser", a->minimiser, "auto (1-D search for one parameter, CMA-ES for more), cmaes or line");
  cmd->add_option("--criterion", a->criterion, "bic (default) or aicc");
  cmd->add_option("--validation-seeds", a->validation_seeds,
                  "Held-out seeds on which the fitted candidates are judged (default: as many as --seeds; 0: judge on the "
                  "fitting seeds)");
  cmd->callback([a] {
    const int code = run_calibration_command(*a, [&] { return run_diagnose(*a); });
    if (code != 0) throw CLI::RuntimeError(code);
  });
}

}  // namespace granevo::driver
