#include "granevo/calibration/diagnosis.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "granevo/error.hpp"
#include "staged_diagnosis.hpp"

namespace granevo::calibration {

using nlohmann::json;

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
json finite_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
}  // namespace

BatchObjective with_box_penalty(BatchObjective objective, double weight) {
  if (!(weight >= 0.0 && std::isfinite(weight))) throw InputError("box penalty weight", "must be finite and >= 0", to_message(weight));
  return [objective = std::move(objective), weight](const std::vector<std::vector<double>>& xs) {
    std::vector<std::vector<double>> clamped = xs;
    std::vector<double> penalty(xs.size(), 0.0);
    for (std::size_t i = 0; i < xs.size(); ++i)
      for (auto& v : clamped[i]) {
        const double c = std::clamp(v, 0.0, 1.0);
        penalty[i] += weight * (v - c) * (v - c);
        v = c;
      }
    std::vector<double> f = objective(clamped);
    for (std::size_t i = 0; i < f.size() && i < penalty.size(); ++i) f[i] += penalty[i];
    return f;
  };
}

CalibrationObjective::CalibrationObjective(ExperimentSimulator& simulator, const Dataset& dataset, ModelSpec base,
                                           const std::vector<EffectDescription>& effects, EvaluationOptions options)
    : simulator_(simulator), dataset_(dataset), base_(std::move(base)), space_(effects), options_(std::move(options)) {
  options_.validate();
  if (space_.effects().empty()) throw InputError("calibration effects", "need at least one effect", "none");
}

ModelSpec CalibrationObjective::model_at_values(const std::vector<double>& values) const {
  ModelSpec m = base_;
  for (const auto& s : space_.settings(values)) m = m.with(s);
  return m;
}

std::vector<double> CalibrationObjective::evaluate(const std::vector<std::vector<double>>& xs) {
  ++batches_;
  // The whole batch (a CMA-ES generation, a grid) as one batch of runs: every rank stays
  // busy; the same evaluations as one by one.
  std::vector<ModelEvaluation> evaluations;
  try {
    std::vector<ModelSpec> models;
    for (const auto& x : xs) models.push_back(model_at_values(space_.from_normalised(x)));
    evaluations = evaluate_models(simulator_, dataset_, models, options_);
  } catch (const std::exception&) {
    evaluations.clear();  // evaluated one by one below, each failure with its own message
  }
  std::vector<double> out;
  for (std::size_t i = 0; i < xs.size(); ++i) {
    const auto& x = xs[i];
    CalibrationStep step;
    step.evaluation = static_cast<int>(history_.size()) + 1;
    step.batch = batches_;
    step.values = space_.from_normalised(x);
    ModelEvaluation ev;
    try {
      ev = i < evaluations.size() ? std::move(evaluations[i]) : evaluate_model(simulator_, dataset_, model_at_values(step.values), options_);
    } catch (const std::exception& e) {
      ev.ok = false;
      ev.message = e.what();
    }
    step.ok = ev.ok;
    step.core_seconds = ev.core_seconds;
    step.message = ev.message;
    step.misfit = ev.ok ? ev.comparison.misfit.neg2_log_likelihood : kInf;
    step.stress_rmse_rel = ev.ok ? ev.comparison.stress_rmse_rel : kInf;
    if (ev.ok && (!best_.ok || step.misfit < best_.comparison.misfit.neg2_log_likelihood)) {
      best_ = std::move(ev);
      best_values_ = step.values;
    }
    step.best_misfit = best_.ok ? best_.comparison.misfit.neg2_log_likelihood : kInf;
    step.best_stress_rmse_rel = best_.ok ? best_.comparison.stress_rmse_rel : kInf;
    out.push_back(step.misfit);
    history_.push_back(std::move(step));
    if (on_step_) on_step_(history_.back());
  }
  return out;
}

BatchObjective CalibrationObjective::as_batch() {
  return [this](const std::vector<std::vector<double>>& xs) { return evaluate(xs); };
}

void CalibrationOptions::validate() const {
  evaluation.validate();
  if (budget < 1) throw InputError("calibration.budget", "must be >= 1", std::to_string(budget));
}

CalibrationResult calibrate(ExperimentSimulator& simulator, const Dataset& dataset, const ModelSpec& base,
                            const std::vector<EffectDescription>& effects, const Minimiser& minimiser,
                            const CalibrationOptions& options, const ModelEvaluation* baseline) {
  options.validate();
  if (!minimiser) throw InputError("calibration.minimiser", "must be set", "an empty function");
  CalibrationResult r;
  for (const auto& e : effects) r.effects.push_back(e.name);
  r.parameter_names = ParameterSpace(effects).names();
  r.before = baseline ? *baseline : evaluate_model(simulator, dataset, base, options.evaluation);
  if (!r.before.ok) {
    r.message = "the base model failed: " + r.before.message;
    return r;
  }
  EvaluationOptions evaluation = options.evaluation;
  if (options.noise_from_base) evaluation.reference_noise = std::make_shared<const NoiseModel>(r.before.comparison.noise);
  CalibrationObjective objective(simulator, dataset, base, effects, evaluation);
  if (options.on_step) {
    std::string names;
    for (const auto& e : effects) names += (names.empty() ? "" : "+") + e.name;
    objective.set_on_step([&options, names](const CalibrationStep& s) { options.on_step(names, s); });
  }
  const int budget = options.budget;
  if (objective.space().dimension() == 0) {
    (void)objective.evaluate({{}});  // a switch without parameters: evaluated once
  } else {
    // The minimiser is the caller's code: whatever it throws ends this calibration only.
    try {
      (void)minimiser(objective.as_batch(), objective.space().initial_normalised(), budget);
    } catch (const std::exception& e) {
      r.message = std::string("the minimiser stopped: ") + e.what();
    }
  }
  r.history = objective.history();
  r.evaluations = static_cast<int>(r.history.size());
  for (const auto& step : r.history) r.core_seconds += step.core_seconds;
  if (!objective.has_best()) {
    if (r.message.empty()) r.message = "no evaluation succeeded";
    if (!r.history.empty()) r.message += " (last: " + r.history.back().message + ")";
    return r;
  }
  r.ok = true;
  r.best_values = objective.best_values();
  r.model = objective.model_at_values(r.best_values);
  r.after = objective.best_evaluation();
  return r;
}

std::string to_string(DiagnosisStrategy s) { return s == DiagnosisStrategy::Staged ? "staged" : "exhaustive"; }

DiagnosisStrategy parse_strategy(const std::string& name, const std::string& where) {
  if (name == "staged") return DiagnosisStrategy::Staged;
  if (name == "exhaustive") return DiagnosisStrategy::Exhaustive;
  throw InputError(where, "must be \"staged\" or \"exhaustive\"", "\"" + name + "\"");
}

void ScreeningDesign::validate() const {
  if (!(particle_fraction > 0.0 && particle_fraction <= 1.0))
    throw InputError("staged.screening.particle_fraction", "must be in (0, 1]", to_message(particle_fraction));
  if (min_particles < 1) throw InputError("staged.screening.min_particles", "must be >= 1", std::to_string(min_particles));
  if (seeds < 1) throw InputError("staged.screening.seeds", "must be >= 1", std::to_string(seeds));
  if (points < 1 || points > 2) throw InputError("staged.screening.points", "must be 1 or 2", std::to_string(points));
}

void DiagnosisOptions::validate() const {
  if (strategy == DiagnosisStrategy::Staged) staged.validate();
  calibration.validate();
  selection.validate();
  locate.validate();
  if (calibration.evaluation.min_replicates < 2)
    throw InputError("diagnosis.calibration.evaluation.min_replicates", "must be >= 2 (the seed noise must be known)",
                     std::to_string(calibration.evaluation.min_replicates));
  const auto& fit = calibration.evaluation.seeds;
  for (std::uint64_t s : validation_seeds)
    if (std::find(fit.begin(), fit.end(), s) != fit.end())
      throw InputError("diagnosis.validation_seeds", "must differ from the calibration seeds", "seed " + std::to_string(s));
  if (!validation_seeds.empty()) {
    EvaluationOptions v = calibration.evaluation;
    v.seeds = validation_seeds;
    v.min_replicates = std::min<int>(v.min_replicates, static_cast<int>(validation_seeds.size()));
    if (validation_seeds.size() < 2)
      throw InputError("diagnosis.validation_seeds", "need at least 2 seeds (the seed noise must be known)",
                       std::to_string(validation_seeds.size()));
    v.validate();
  }
}

namespace {

Diagnosis diagnose_exhaustive(ExperimentSimulator& simulator, const Dataset& dataset, const ModelSpec& base,
                              const std::vector<EffectDescription>& candidates, const Minimiser& minimiser,
                              const DiagnosisOptions& options) {
  Diagnosis d;
  d.strategy = DiagnosisStrategy::Exhaustive;
  const int n_experiments = static_cast<int>(dataset.experiments.size());
  auto account = [&](const std::string& stage, int evaluations, int seeds, double core_seconds) {
    auto it = std::find_if(d.stages.begin(), d.stages.end(), [&](const StageRecord& r) { return r.name == stage; });
    if (it == d.stages.end()) d.stages.push_back({stage, 0, 0, 0.0}), it = d.stages.end() - 1;
    it->evaluations += evaluations;
    it->runs += evaluations * n_experiments * seeds;
    it->core_seconds += core_seconds;
    d.runs += evaluations * n_experiments * seeds;
    d.core_seconds += core_seconds;
    if (options.on_progress) options.on_progress({stage, "", d.runs, d.core_seconds});
  };
  const int k_fit = static_cast<int>(options.calibration.evaluation.seeds.size());
  d.baseline = evaluate_model(simulator, dataset, base, options.calibration.evaluation);
  account("base", 1, k_fit, d.baseline.core_seconds);
  if (!d.baseline.ok) {
    d.message = "the base model failed: " + d.baseline.message;
    return d;
  }
  d.failures = locate_failures(d.baseline.comparison, experiment_features(dataset), options.locate);
  const bool validate = !options.validation_seeds.empty();
  EvaluationOptions held_out = options.calibration.evaluation;
  if (validate) {
    d.validation_seeds = options.validation_seeds;
    held_out.seeds = options.validation_seeds;
    held_out.min_replicates = std::min<int>(held_out.min_replicates, static_cast<int>(held_out.seeds.size()));
    d.validation_baseline = evaluate_model(simulator, dataset, base, held_out);
    account("base_held_out", 1, static_cast<int>(held_out.seeds.size()), d.validation_baseline.core_seconds);
    if (!d.validation_baseline.ok) {
      d.message = "the base model failed on the validation seeds: " + d.validation_baseline.message;
      return d;
    }
    if (options.calibration.noise_from_base)
      held_out.reference_noise = std::make_shared<const NoiseModel>(d.validation_baseline.comparison.noise);
  }
  const FitSummary before = summarize(validate ? d.validation_baseline.comparison : d.baseline.comparison);
  std::vector<CandidateFit> fits;
  int index = 0;
  for (const auto& effect : candidates) {
    if (options.on_candidate) options.on_candidate(effect.name, ++index, static_cast<int>(candidates.size()));
    CandidateFit fit;
    fit.effect = effect.name;
    fit.n_parameters = static_cast<int>(effect.parameters.size());
    fit.signatures = effect.signatures;
    CalibrationResult r;
    r.effects = {effect.name};
    if (base.find(effect.name)) {
      r.message = "already in the base model";
    } else {
      try {
        r = calibrate(simulator, dataset, base, {effect}, minimiser, options.calibration, &d.baseline);
      } catch (const std::exception& e) {
        r.ok = false;
        r.message = e.what();
      }
    }
    ModelEvaluation v;
    if (r.ok && validate) {
      try {
        v = evaluate_model(simulator, dataset, r.model, held_out);
      } catch (const std::exception& e) {
        v.ok = false;
        v.message = e.what();
      }
      account("validate", 1, static_cast<int>(held_out.seeds.size()), v.core_seconds);
      if (!v.ok) {
        r.ok = false;
        r.message = "the fitted model failed on the validation seeds: " + v.message;
      }
    }
    fit.ok = r.ok;
    fit.message = r.message;
    if (r.ok) {
      fit.after = summarize(validate ? v.comparison : r.after.comparison);
      fit.remaining_failures = remaining_failures(
          locate_failures(validate ? v.comparison : r.after.comparison, experiment_features(dataset), options.locate),
          options.selection);
      const ParameterSpace space({effect});
      fit.parameters = space.settings(r.best_values).front().parameters;
      fit.at_range_edge = space.at_range_edge(r.best_values);
    }
    account("calibrate", r.evaluations, k_fit, r.core_seconds);
    fits.push_back(std::move(fit));
    d.calibrations.push_back(std::move(r));
    if (validate) d.validations.push_back(std::move(v));
  }
  d.selection = select_effect(before, fits, coverage(dataset, options.selection), options.selection);
  d.ok = true;
  return d;
}

}  // namespace

Diagnosis diagnose(ExperimentSimulator& simulator, const Dataset& dataset, const ModelSpec& base,
                   const std::vector<EffectDescription>& candidates, const Minimiser& minimiser,
                   const DiagnosisOptions& options) {
  options.validate();
  if (options.strategy == DiagnosisStrategy::Staged) return detail::diagnose_staged(simulator, dataset, base, candidates, options);
  return diagnose_exhaustive(simulator, dataset, base, candidates, minimiser, options);
}

json to_json(const CalibrationStep& s) {
  return {{"evaluation", s.evaluation},
          {"batch", s.batch},
          {"values", s.values},
          {"status", s.ok ? "ok" : "failed"},
          {"message", s.message},
          {"core_seconds", s.core_seconds},
          {"misfit", finite_or_null(s.misfit)},
          {"stress_rmse_rel", finite_or_null(s.stress_rmse_rel)},
          {"best_misfit", finite_or_null(s.best_misfit)},
          {"best_stress_rmse_rel", finite_or_null(s.best_stress_rmse_rel)}};
}

json to_json(const CalibrationResult& r) {
  json history = json::array();
  for (const auto& s : r.history) history.push_back(to_json(s));
  json j = {{"effects", r.effects},
            {"parameter_names", r.parameter_names},
            {"status", r.ok ? "ok" : "failed"},
            {"message", r.message},
            {"evaluations", r.evaluations},
            {"core_seconds", r.core_seconds},
            {"history", history}};
  if (r.ok) {
    j["best_values"] = r.best_values;
    j["model"] = to_json(r.model);
    j["error_before"] = r.before.comparison.stress_rmse_rel;
    j["error_after"] = r.after.comparison.stress_rmse_rel;
    j["misfit_before"] = r.before.comparison.misfit.neg2_log_likelihood;
    j["misfit_after"] = r.after.comparison.misfit.neg2_log_likelihood;
  }
  return j;
}

json to_json(const DiagnosisForecast& f) {
  return {{"runs", f.runs},
          {"core_seconds", f.core_seconds},
          {"core_hours", f.core_seconds / 3600.0},
          {"runs_done", f.runs_done},
          {"core_hours_done", f.core_seconds_done / 3600.0},
          {"refined", f.refined},
          {"pairs", f.pairs},
          {"core_seconds_correction", f.cost_correction}};
}

json to_json(const Diagnosis& d) {
  json stages = json::array();
  for (const auto& st : d.stages)
    stages.push_back({{"name", st.name}, {"evaluations", st.evaluations}, {"runs", st.runs},
                      {"core_seconds", st.core_seconds}, {"core_hours", st.core_seconds / 3600.0}});
  json j = {{"status", d.ok ? "ok" : "failed"}, {"message", d.message}, {"core_seconds", d.core_seconds},
            {"strategy", to_string(d.strategy)}, {"runs", d.runs}, {"stages", stages}};
  if (d.strategy == DiagnosisStrategy::Staged) {
    json screening = json::array();
    for (const auto& c : d.screening)
      screening.push_back({{"effect", c.effect},
                           {"usable", c.usable},
                           {"message", c.message},
                           {"x", c.x},
                           {"values", c.values},
                           {"predicted_gain", c.predicted_gain},
                           {"gain_sd", c.gain_sd},
                           {"optimistic_gain", finite_or_null(c.optimistic_gain)},
                           {"charge", c.charge},
                           {"decorrelation", c.decorrelation},
                           {"profile", {{"x", c.profile_x}, {"gain", c.profile_gain}, {"gain_sd", c.profile_sd}}},
                           {"refined", c.refined},
                           {"reason", c.reason},
                           {"runs", c.runs},
                           {"core_seconds", c.core_seconds}});
    j["screening"] = {{"design", d.screening_design}, {"candidates", screening}};
    if (d.forecast.made) j["forecast"] = to_json(d.forecast);
  }
  if (!d.ok) return j;
  const json s = to_json(d.selection);
  j["criterion"] = s["criterion"];
  j["ranking"] = s["ranking"];
  j["verdict"] = s["verdict"];
  j["baseline"] = s["baseline"];
  j["baseline"]["comparison"] = to_json(d.baseline.comparison);
  j["failures"] = to_json(d.failures);
  if (!d.validation_seeds.empty()) {
    // The ranking above was made on these held-out seeds; "baseline" is their base model.
    j["validation"] = {{"seeds", d.validation_seeds},
                       {"note", "candidates fitted on the calibration seeds, judged on these held-out seeds"},
                       {"fit_seeds_baseline", to_json(summarize(d.baseline.comparison))}};
    j["baseline"]["comparison"] = to_json(d.validation_baseline.comparison);
    json v = json::array();
    for (std::size_t i = 0; i < d.validations.size(); ++i) {
      const auto& ev = d.validations[i];
      v.push_back({{"effect", i < d.calibrations.size() && !d.calibrations[i].effects.empty() ? d.calibrations[i].effects.front() : ""},
                   {"status", ev.ok ? "ok" : "failed"},
                   {"stress_rmse_rel", ev.ok ? json(ev.comparison.stress_rmse_rel) : json(nullptr)},
                   {"misfit", ev.ok ? json(ev.comparison.misfit.neg2_log_likelihood) : json(nullptr)}});
    }
    j["validation"]["candidates"] = v;
  }
  json calibrations = json::array();
  for (const auto& c : d.calibrations) calibrations.push_back(to_json(c));
  j["calibrations"] = calibrations;
  return j;
}

}  // namespace granevo::calibration
