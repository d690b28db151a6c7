// `granevo diagnose DATASET [--model MODEL.json] --out DIR`: calibrate every candidate effect
// on top of the model, rank them with an information criterion and give the verdict
// (diagnosis.json, report.md, ranking.png, overlay.png, models/EFFECT.json).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <optional>

#include "calibration_cli.hpp"
#include "commands.hpp"
#include "granevo/calibration/preparation.hpp"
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

// Core-seconds of one engine run, for the plan and the ETA: the session's cost model
// (granevo/runs/cost_model.hpp: this machine's figures, measured once and cached, the steps
// the protocol implies per stage, corrected by every run that ends).
calibration::RunCostModel session_cost_model(const CalibrationSession& s) {
  auto* sim = s.simulator.get();
  return [sim](const calibration::Experiment& e, const calibration::ModelSpec& m) {
    try {
      return sim->cost_model().predict(calibration::LiggghtsSimulator::particle_for(e), sim->protocol_for(e, m)).core_seconds;
    } catch (const std::exception&) {
      return 0.0;
    }
  };
}

std::string duration_text(double s) {
  char b[48];
  if (!(s >= 0.0) || !std::isfinite(s)) return "?";
  if (s < 90.0) std::snprintf(b, sizeof b, "%.0f s", s);
  else if (s < 5400.0) std::snprintf(b, sizeof b, "%.0f min", s / 60.0);
  else std::snprintf(b, sizeof b, "%.1f h", s / 3600.0);
  return b;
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
  // Sample preparation is a nuisance, not physics: where the dataset does not say how densely
  // a sample was packed (no initial packing fraction) and the model does not fix it, another
  // preparation competes with every physical candidate (issue 13: data packed at friction 0.25
  // and no phi made "friction resolved" at 0.093 among physical candidates alone). The
  // packing_friction effect stands for it, added to an explicit candidate list.
  {
    const calibration::PreparationSpec prep = calibration::preparation_spec(s.model.preparation);
    bool phi_missing = false;
    for (const auto& e : s.dataset.experiments) phi_missing = phi_missing || !prep.target_for(e);
    const bool listed = std::any_of(candidates.begin(), candidates.end(),
                                    [](const calibration::EffectDescription& e) { return e.name == "packing_friction"; });
    if (phi_missing && !listed && !s.model.find("packing_friction") && s.bound_library.contains("packing_friction") &&
        !a.no_preparation_candidate) {
      candidates.push_back(s.bound_library.get("packing_friction"));
      progress(a, "diagnose",
               "candidate packing_friction added: the dataset does not give every sample's initial packing fraction, so "
               "another sample preparation competes with the physical candidates (--no-preparation-candidate leaves it out)");
    }
  }

  calibration::DiagnosisOptions o;
  o.strategy = calibration::parse_strategy(a.strategy, "--strategy");
  o.staged.screening.particle_fraction = a.screen_fraction;
  o.staged.screening.seeds = a.screen_seeds;
  o.staged.screening.points = a.screen_points;
  o.staged.screening.pressure_subset = !a.no_subset;
  o.staged.refinements = a.refinements;
  o.staged.max_refined = a.max_refined;
  o.staged.max_pairs = a.max_pairs;
  o.staged.forward = !a.no_pairs;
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
  // The plan, before the first run. A resumed diagnosis (its ledger holds runs) plans again,
  // for its ETA, with the cost model corrected on this machine's runs; plan.json keeps the
  // plan made before the first run (what plan-vs-spent comparisons need) and the new one goes
  // to plan_resumed.json.
  const calibration::DiagnosisPlan plan =
      calibration::plan_diagnosis(*s.simulator, s.dataset, s.model, candidates, o, session_cost_model(s), s.service->concurrency());
  const json plan_json = calibration::to_json(plan);
  const bool resumed = s.service->ledger_runs_at_open() > 0 && fs::exists(s.out / "plan.json");
  const json first_plan = resumed ? io::read_json(s.out / "plan.json") : plan_json;
  io::write_json(s.out / (resumed ? "plan_resumed.json" : "plan.json"), plan_json);
  if (a.estimate) {
    if (a.json) std::cout << plan_json.dump(2) << "\n";
    else std::cout << calibration::plan_text(plan);
    return 0;
  }
  if (!a.quiet) std::cerr << calibration::plan_text(plan);
  s.service->progress().set_total(plan.runs);
  o.on_stage = [&](const std::string& stage, const std::string& who, long runs) {
    s.service->progress().set_stage(stage, runs);
    s.service->progress().set_candidate(who.size() > 60 ? who.substr(0, 57) + "..." : who);
  };
  const auto started = std::chrono::steady_clock::now();
  // After screening the forecast replaces the plan's assumed number of refined candidates.
  o.run_cost = session_cost_model(s);
  std::optional<calibration::DiagnosisForecast> forecast;
  o.on_forecast = [&](const calibration::DiagnosisForecast& f) {
    forecast = f;
    std::string who;
    for (const auto& n : f.refined) who += (who.empty() ? "" : ", ") + n;
    char line[320];
    std::snprintf(line, sizeof line, "forecast after screening: %d runs, %.3f core-h in all (plan: %d, %.3f); refine %s%s",
                  f.runs, f.core_seconds / 3600.0, plan.runs, plan.core_seconds / 3600.0, who.empty() ? "none" : who.c_str(),
                  f.pairs ? ", then one pair" : "");
    progress(a, "diagnose", line);
    s.service->progress().set_total(std::max(f.runs, f.runs_done));
  };
  o.on_progress = [&](const calibration::DiagnosisProgress& p) {
    // ETA: the plan's remaining runs (the forecast's once the screening has ended), its cost
    // per run corrected by what the finished runs actually cost, at the core-seconds per
    // second seen so far.
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    const int expected_runs = forecast ? forecast->runs : plan.runs;
    const double expected_core = forecast ? forecast->core_seconds : plan.core_seconds;
    const int planned_runs = p.runs_done <= expected_runs ? expected_runs : std::max(plan.runs_max, p.runs_done);
    const double planned_core = p.runs_done <= expected_runs ? expected_core : plan.core_seconds_max;
    const double predicted_so_far = planned_core * p.runs_done / std::max(1, planned_runs);
    const double correction = predicted_so_far > 0.0 && p.core_seconds > 0.0 ? p.core_seconds / predicted_so_far : 1.0;
    const double rate = wall > 0.0 ? p.core_seconds / wall : 0.0;
    const double left = std::max(0.0, planned_core - predicted_so_far) * correction;
    const double eta = rate > 0.0 ? left / rate : -1.0;
    char line[256];
    std::snprintf(line, sizeof line, "stage %s%s%s: %d / %d runs %s (<= %d), %.3f core-h spent, ETA %s", p.stage.c_str(),
                  p.candidate.empty() ? "" : ", ", p.candidate.c_str(), p.runs_done, expected_runs,
                  forecast ? "forecast" : "planned", plan.runs_max,
                  p.core_seconds / 3600.0, duration_text(eta).c_str());
    progress(a, "diagnose", line);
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
  j["plan"] = first_plan;  // a resume's own plan is in plan_resumed.json
  io::write_json(s.out / "diagnosis.json", j);
  io::write_text(s.out / "report.md", calibration::diagnosis_report(s.dataset, s.model, d));
  if (!d.ok) {
    std::cout << "status: failed\nmessage: " << d.message << "\n";
    return 1;
  }
  fs::create_directories(s.out / "models");
  auto joined = [](const std::vector<std::string>& v) {
    std::string n;
    for (const auto& x : v) n += (n.empty() ? "" : "+") + x;
    return n;
  };
  for (const auto& c : d.calibrations)
    if (c.ok && !c.effects.empty()) io::write_json(s.out / "models" / (joined(c.effects) + ".json"), calibration::to_json(c.model));
  // Overlay: the base model and the top-ranked candidate.
  // (On the held-out seeds when there are any: those are the numbers the ranking used.)
  const bool held_out = !d.validation_seeds.empty();
  std::vector<calibration::OverlayModel> models{{"base model", held_out ? &d.validation_baseline : &d.baseline}};
  if (!d.selection.ranking.empty() && d.selection.ranking.front().ok)
    for (std::size_t i = 0; i < d.calibrations.size(); ++i) {
      const auto& c = d.calibrations[i];
      if (c.ok && !c.effects.empty() && joined(c.effects) == d.selection.ranking.front().effect &&
          (!held_out || (i < d.validations.size() && d.validations[i].ok)))
        models.push_back({"+ " + joined(c.effects), held_out ? &d.validations[i] : &c.after});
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
    if (r.status == "screened_out") {
      std::cout << "screened out, delta <= " << (r.optimistic_delta ? *r.optimistic_delta : 0.0) << " (" << r.message << ")\n";
      continue;
    }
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
  cmd->add_option("--strategy", a->strategy,
                  "staged (default: screen every candidate cheaply, fit only those that can decide the verdict) or "
                  "exhaustive (fit every candidate with --budget evaluations)");
  cmd->add_flag("--estimate", a->estimate, "Print the run plan (runs, core-hours, wall time per stage) and exit");
  cmd->add_flag("--json", a->json, "With --estimate: the plan as JSON");
  cmd->add_option("--screen-fraction", a->screen_fraction,
                  "Staged: screening packings have this fraction of each experiment's particles (default 1/3, at least 64)");
  cmd->add_option("--screen-seeds", a->screen_seeds, "Staged: seeds per screening evaluation (default " + std::to_string(a->screen_seeds) + ")");
  cmd->add_option("--screen-points", a->screen_points, "Staged: screened values per parameter, 1 or 2 (default " + std::to_string(a->screen_points) + ")");
  cmd->add_flag("--screen-all-pressures", a->no_subset,
                "Staged: screen every experiment (default: per shape the lowest, a middle and the highest pressure)");
  cmd->add_option("--refinements", a->refinements, "Staged: full-design evaluations per refined candidate (default " +
                      std::to_string(a->refinements) + ")");
  cmd->add_option("--max-refined", a->max_refined, "Staged: refine at most this many candidates (default 0: no limit)");
  cmd->add_flag("--no-pairs", a->no_pairs, "Staged: do not try the best effect plus each other one");
  cmd->add_flag("--no-preparation-candidate", a->no_preparation_candidate,
                "Do not add packing_friction (another sample preparation) to an explicit --candidates list where the dataset "
                "does not give every sample's initial packing fraction");
  cmd->add_option("--max-pairs", a->max_pairs, "Staged: refine at most this many pairs (default " + std::to_string(a->max_pairs) + ")");
  cmd->add_option("--validation-seeds", a->validation_seeds,
                  "Held-out seeds on which the fitted candidates are judged (default: as many as --seeds; 0: judge on the "
                  "fitting seeds)");
  cmd->callback([a] {
    const int code = run_calibration_command(*a, [&] { return run_diagnose(*a); });
    if (code != 0) throw CLI::RuntimeError(code);
  });
}

}  // namespace granevo::driver
