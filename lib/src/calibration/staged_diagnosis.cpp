// The staged diagnosis (docs/calibration.md, "The staged diagnosis"): the base model on the
// fit and held-out seeds; every candidate screened on a cheap design (smaller packings, fewer
// seeds, per shape the extreme and middle pressures); a response model per candidate that
// predicts, on the full design, its best parameters, the gain and an optimistic bound; the
// candidates whose bound can still decide the verdict fitted on the full design (at the
// predicted best, then at the prediction corrected by that evaluation) and judged on the
// held-out seeds; the best effect plus each other one when no single effect explains the
// data. Candidates stopped early keep their bound in the ranking, with the reason.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <map>
#include <set>

#include "granevo/calibration/diagnosis.hpp"
#include "granevo/calibration/stats.hpp"
#include "granevo/error.hpp"
#include "staged_diagnosis.hpp"
#include "text.hpp"

namespace {
// GRANEVO_DEBUG_STAGED=1 prints the staged strategy's internals to stderr; any other value is
// a file they are appended to (for runs whose stderr is captured, as the CLI tests do).
std::FILE* staged_debug() {
  const char* v = std::getenv("GRANEVO_DEBUG_STAGED");
  if (!v || !*v) return nullptr;
  if (std::string(v) == "1") return stderr;
  static std::FILE* f = std::fopen(v, "a");
  return f ? f : stderr;
}
}  // namespace

namespace granevo::calibration::detail {

using nlohmann::json;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();


// Experiments with the same particle (sphere radius and centres) share a group.
std::string shape_group(const Experiment& e) {
  std::string key = fmt("r%.9g", e.shape.sphere_radius);
  for (const auto& c : e.shape.centers)
    key += fmt(";%.6g", c.x() / e.shape.sphere_radius) + fmt(",%.6g", c.y() / e.shape.sphere_radius) +
           fmt(",%.6g", c.z() / e.shape.sphere_radius);
  return key;
}

// The response scale of the staged diagnosis: stress features keep the comparison's (the
// change is relative), volumetric strain gets a fixed 1e-3 (the change is absolute: the base
// model's volumetric strain can be near zero, and its size differs between the screening and
// the full design).
constexpr double kVolumetricScale = 1e-3;
FeatureSamples response_features(const Experiment& e, const SimulatedBand& band, const MisfitOptions& mo) {
  FeatureSamples f = feature_samples(e, band, mo);
  for (std::size_t i = 0; i < f.keys.size(); ++i)
    if (f.keys[i].rfind("volumetric", 0) == 0) f.scale(static_cast<Eigen::Index>(i)) = kVolumetricScale;
  return f;
}

// Screening points of one effect: per parameter the two ends of its range when its off value
// lies inside, else the middle and the far end (points = 1: the far end only).
std::vector<std::vector<double>> screening_points(const std::vector<double>& x_off, int points) {
  if (x_off.empty()) return {{}};
  std::vector<std::vector<double>> out;
  for (std::size_t i = 0; i < x_off.size(); ++i) {
    const double off = x_off[i];
    std::vector<double> values;
    if (off <= 0.02) values = points >= 2 ? std::vector<double>{0.5, 1.0} : std::vector<double>{1.0};
    else if (off >= 0.98) values = points >= 2 ? std::vector<double>{0.5, 0.0} : std::vector<double>{0.0};
    else values = points >= 2 ? std::vector<double>{0.0, 1.0} : std::vector<double>{off < 0.5 ? 1.0 : 0.0};
    for (double v : values) {
      auto x = x_off;
      x[i] = v;
      out.push_back(x);
    }
  }
  return out;
}

double evaluation_cost(const Dataset& data, const ModelSpec& model, int seeds, const RunCostModel& cost) {
  double c = 0.0;
  for (const auto& e : data.experiments) c += seeds * cost(e, model);
  return c;
}

ModelSpec with_effect_at(const ModelSpec& base, const EffectDescription& effect, const std::vector<double>& x) {
  const ParameterSpace space({effect});
  ModelSpec m = base;
  for (const auto& s : space.settings(space.from_normalised(x))) m = m.with(s);
  return m;
}

}  // namespace

// The screening design: per shape group the lowest, a middle and the highest pressure (all
// experiments when a group has three or fewer, or without pressure_subset), each at the
// smallest packing >= particle_fraction x its count (and min_particles) the simulator accepts.
std::vector<ModelSpec> screened_models(const ModelSpec& base, const std::vector<EffectDescription>& candidates, int points) {
  std::vector<ModelSpec> out;
  for (const auto& effect : candidates) {
    if (base.find(effect.name)) continue;
    for (const auto& x : screening_points(ParameterSpace({effect}).initial_normalised(), points))
      out.push_back(with_effect_at(base, effect, x));
  }
  return out;
}

Dataset screening_dataset(ExperimentSimulator& sim, const Dataset& data, const ModelSpec& base, const ScreeningDesign& sd,
                          const std::vector<ModelSpec>& screened, json* info) {
  std::map<std::string, std::vector<std::size_t>> groups;
  for (std::size_t i = 0; i < data.experiments.size(); ++i) groups[shape_group(data.experiments[i])].push_back(i);
  std::set<std::size_t> chosen;
  for (auto& [key, members] : groups) {
    std::sort(members.begin(), members.end(), [&](std::size_t a, std::size_t b) {
      return data.experiments[a].confining_pressure_Pa < data.experiments[b].confining_pressure_Pa;
    });
    if (!sd.pressure_subset || members.size() <= 3) {
      chosen.insert(members.begin(), members.end());
      continue;
    }
    chosen.insert(members.front());
    chosen.insert(members.back());
    const double mid = 0.5 * (std::log(data.experiments[members.front()].confining_pressure_Pa) +
                              std::log(data.experiments[members.back()].confining_pressure_Pa));
    std::size_t best = members[1];
    for (std::size_t k = 1; k + 1 < members.size(); ++k)
      if (std::fabs(std::log(data.experiments[members[k]].confining_pressure_Pa) - mid) <
          std::fabs(std::log(data.experiments[best].confining_pressure_Pa) - mid))
        best = members[k];
    chosen.insert(best);
  }
  Dataset screen;
  screen.name = data.name + " (screening design)";
  screen.folder = data.folder;
  json design = {{"particle_fraction", sd.particle_fraction}, {"min_particles", sd.min_particles}, {"seeds", sd.seeds},
                 {"pressure_subset", sd.pressure_subset}, {"points", sd.points}, {"experiments", json::array()}};
  for (std::size_t i : chosen) {
    Experiment e = data.experiments[i];
    const int full = e.n_particles;
    int n = std::min(full, std::max(sd.min_particles, static_cast<int>(std::lround(sd.particle_fraction * full))));
    std::string why;
    while (true) {
      e.n_particles = n;
      why = sim.check(e, base);
      // Every screened model must run at this size too: a size spread of 1.15 needs wider
      // lateral plates than the base's spheres (64 polydisperse trimers fail the engine's
      // plate-width check where 64 monodisperse ones pass).
      for (std::size_t m = 0; m < screened.size() && why.empty(); ++m) why = sim.check(e, screened[m]);
      if (why.empty() || n >= full) break;
      n = std::min(full, std::max(n + 1, static_cast<int>(std::ceil(n * 1.03))));
    }
    if (!why.empty()) e.n_particles = full;
    design["experiments"].push_back({{"id", e.id}, {"n_particles", e.n_particles}, {"full_n_particles", full}});
    screen.experiments.push_back(std::move(e));
  }
  if (info) *info = design;
  return screen;
}

namespace {

struct Staged {
  Staged(ExperimentSimulator& s, const Dataset& da, const ModelSpec& b, const DiagnosisOptions& op, Diagnosis& di)
      : sim(s), data(da), base(b), o(op), d(di) {}
  ExperimentSimulator& sim;
  const Dataset& data;
  const ModelSpec& base;
  const DiagnosisOptions& o;
  Diagnosis& d;
  int n_bins = 0;

  // ---- bookkeeping
  StageRecord& stage(const std::string& name) {
    for (auto& s : d.stages)
      if (s.name == name) return s;
    d.stages.push_back({name, 0, 0, 0.0});
    return d.stages.back();
  }

  std::vector<ModelEvaluation> evaluate(const Dataset& dataset, const std::vector<ModelSpec>& models,
                                        const EvaluationOptions& options, const std::string& stage_name,
                                        const std::vector<std::string>& labels) {
    // Every model of the stage in one batch (evaluate_models: one simulate_batch call keeps
    // every thread or MPI rank busy across candidates); a batch the simulator refuses as a
    // whole falls back to one model at a time.
    if (o.on_stage) {
      std::string who;
      std::vector<std::string> seen;
      for (const auto& l : labels)
        if (!l.empty() && std::find(seen.begin(), seen.end(), l) == seen.end()) {
          seen.push_back(l);
          who += (who.empty() ? "" : ", ") + l;
        }
      o.on_stage(stage_name, who, static_cast<long>(models.size() * dataset.experiments.size() * options.seeds.size()));
    }
    std::vector<ModelEvaluation> all;
    try {
      all = evaluate_models(sim, dataset, models, options);
    } catch (const std::exception&) {
      all.clear();
      for (const auto& m : models) {
        ModelEvaluation ev;
        try {
          ev = evaluate_model(sim, dataset, m, options);
        } catch (const std::exception& e) {
          ev.ok = false;
          ev.message = e.what();
        }
        all.push_back(std::move(ev));
      }
    }
    std::vector<ModelEvaluation> out;
    for (std::size_t i = 0; i < models.size(); ++i) {
      ModelEvaluation ev = std::move(all[i]);
      const int runs = static_cast<int>(dataset.experiments.size() * options.seeds.size());
      StageRecord& s = stage(stage_name);
      s.evaluations += 1;
      s.runs += runs;
      s.core_seconds += ev.core_seconds;
      d.runs += runs;
      d.core_seconds += ev.core_seconds;
      if (o.on_progress) o.on_progress({stage_name, i < labels.size() ? labels[i] : std::string(), d.runs, d.core_seconds});
      out.push_back(std::move(ev));
    }
    return out;
  }
  ModelEvaluation evaluate_one(const Dataset& dataset, const ModelSpec& m, const EvaluationOptions& options,
                               const std::string& stage_name, const std::string& label) {
    return std::move(evaluate(dataset, {m}, options, stage_name, {label}).front());
  }

  // ---- the full design's base, as the response model's target
  ResponseTarget target;
  void make_target() {
    const MisfitOptions& mo = o.calibration.evaluation.comparison.misfit;
    for (std::size_t i = 0; i < data.experiments.size(); ++i) {
      const Experiment& e = data.experiments[i];
      const ExperimentNoise* noise = d.baseline.comparison.noise.find(e.id);
      if (!noise) throw InputError("staged diagnosis", "the base model's noise model lacks an experiment", e.id);
      TargetExperiment t;
      t.id = e.id;
      t.group = shape_group(e);
      t.confining_pressure_Pa = e.confining_pressure_Pa;
      t.n_particles = e.n_particles;
      const FeatureSamples f = response_features(e, d.baseline.bands[i], mo);
      t.keys = f.keys;
      t.base_mean = f.mean();
      t.measured = f.measured;
      t.scale = f.scale;
      t.sigma = misfit_covariance(*noise, mo);
      // One replicate's variance as estimated, without the inflation that corrects the
      // inverse of an estimated covariance (that is for chi2, not for a variance).
      t.relative_variance = noise->replicate_covariance.diagonal().cwiseQuotient(f.scale.cwiseAbs2()) /
                            std::max(1.0, noise->inflation);
      target.experiments.push_back(std::move(t));
    }
  }

  // ---- the screening design
  Dataset screen;
  EvaluationOptions screen_eval;
  std::vector<ScreenedExperiment> screened;
  bool screening_ok = false;

  void make_screening_design(const std::vector<EffectDescription>& candidates) {
    screen = screening_dataset(sim, data, base, o.staged.screening, screened_models(base, candidates, o.staged.screening.points),
                               &d.screening_design);
    screen_eval = o.calibration.evaluation;
    screen_eval.reference_noise.reset();
    const int k = std::max(1, std::min<int>(o.staged.screening.seeds, static_cast<int>(screen_eval.seeds.size())));
    screen_eval.seeds.resize(static_cast<std::size_t>(k));
    screen_eval.min_replicates = std::min(screen_eval.min_replicates, k);
    d.screening_design["seeds_used"] = screen_eval.seeds;
  }

  void screen_base() {
    const ModelEvaluation ev = evaluate_one(screen, base, screen_eval, "screening_base", "");
    if (!ev.ok) {
      d.screening_design["status"] = "failed: " + ev.message;
      return;
    }
    const MisfitOptions& mo = screen_eval.comparison.misfit;
    for (std::size_t i = 0; i < screen.experiments.size(); ++i) {
      const Experiment& e = screen.experiments[i];
      ScreenedExperiment s;
      s.id = e.id;
      s.group = shape_group(e);
      s.confining_pressure_Pa = e.confining_pressure_Pa;
      s.base = response_features(e, ev.bands[i], mo);
      s.seeds = ev.replicate_seeds[i];
      // One screening replicate's relative variance: the full design's (well estimated,
      // pooled over experiments and seeds) times the size ratio (scatter variance ~ 1/size).
      const auto t = std::find_if(target.experiments.begin(), target.experiments.end(), [&](const auto& x) { return x.id == e.id; });
      const double ratio = t != target.experiments.end() ? static_cast<double>(t->n_particles) / e.n_particles : 1.0;
      if (t != target.experiments.end() && t->keys == s.base.keys) {
        s.relative_variance = t->relative_variance * ratio;
      } else if (const ExperimentNoise* n = ev.comparison.noise.find(e.id); n && n->known) {
        s.relative_variance = n->replicate_covariance.diagonal().cwiseQuotient(s.base.scale.cwiseAbs2()) / std::max(1.0, n->inflation);
      } else {
        s.relative_variance = Eigen::VectorXd::Constant(static_cast<Eigen::Index>(s.base.keys.size()), 0.04);
      }
      screened.push_back(std::move(s));
    }
    screening_ok = true;
    d.screening_design["status"] = "ok";
  }

  // ---- candidates
  struct Candidate {
    std::vector<const EffectDescription*> effects;  // one, or two for a pair
    std::string name;
    int k = 0;
    double charge = 0.0;
    std::vector<std::unique_ptr<EffectResponse>> own;  // single: its response
    std::vector<const EffectResponse*> responses;      // per effect
    ResponseFit fit;                                   // the screening's prediction
    ScreeningSummary summary;
    CalibrationResult calibration;
    ModelEvaluation validation;
    CandidateFit result;
    bool screened = false, refined = false, failed = false;
    std::string fail_message;
    std::vector<double> values_at(const std::vector<std::vector<double>>& x) const {
      std::vector<double> flat;
      for (const auto& xi : x) flat.insert(flat.end(), xi.begin(), xi.end());
      return flat;
    }
  };
  std::vector<Candidate> singles;
  std::vector<Candidate> pairs;

  ParameterSpace space_of(const Candidate& c) const {
    std::vector<EffectDescription> e;
    for (const auto* p : c.effects) e.push_back(*p);
    return ParameterSpace(e);
  }
  ModelSpec model_at(const Candidate& c, const std::vector<double>& x) const {
    const ParameterSpace space = space_of(c);
    ModelSpec m = base;
    for (const auto& s : space.settings(space.from_normalised(x))) m = m.with(s);
    return m;
  }
  std::vector<std::vector<double>> split(const Candidate& c, const std::vector<double>& flat) const {
    std::vector<std::vector<double>> out;
    std::size_t at = 0;
    for (const auto* e : c.effects) {
      out.emplace_back(flat.begin() + static_cast<long>(at), flat.begin() + static_cast<long>(at + e->parameters.size()));
      at += e->parameters.size();
    }
    return out;
  }
  std::vector<ResponseTerm> terms(const Candidate& c) const {
    std::vector<ResponseTerm> t;
    for (const auto* r : c.responses) t.push_back({r});
    return t;
  }

  void screen_candidates(const std::vector<EffectDescription>& candidates) {
    const int points = o.staged.screening.points;
    std::vector<ModelSpec> models;
    std::vector<std::string> labels;
    std::vector<std::pair<std::size_t, std::vector<double>>> where;  // (candidate, x)
    for (const auto& effect : candidates) {
      Candidate c;
      c.effects = {&effect};
      c.name = effect.name;
      c.k = static_cast<int>(effect.parameters.size());
      c.charge = information_criterion(0.0, c.k, n_bins, o.selection.criterion);
      c.summary.effect = c.name;
      c.summary.charge = c.charge;
      if (base.find(effect.name)) {
        c.failed = true;
        c.fail_message = "already in the base model";
      }
      singles.push_back(std::move(c));
    }
    if (!screening_ok) return;
    for (std::size_t i = 0; i < singles.size(); ++i) {
      if (singles[i].failed) continue;
      const ParameterSpace space = space_of(singles[i]);
      for (const auto& x : screening_points(space.initial_normalised(), points)) {
        models.push_back(model_at(singles[i], x));
        labels.push_back(singles[i].name);
        where.push_back({i, x});
      }
    }
    const std::vector<ModelEvaluation> evs = evaluate(screen, models, screen_eval, "screening", labels);
    const MisfitOptions& mo = screen_eval.comparison.misfit;
    std::vector<std::vector<ScreeningPoint>> points_of(singles.size());
    for (std::size_t j = 0; j < evs.size(); ++j) {
      auto& [i, x] = where[j];
      ScreeningPoint p;
      p.x = x;
      p.ok = evs[j].ok;
      if (p.ok)
        for (std::size_t e = 0; e < screen.experiments.size(); ++e) {
          p.experiments.push_back(response_features(screen.experiments[e], evs[j].bands[e], mo));
          p.seeds.push_back(evs[j].replicate_seeds[e]);
        }
      else
        singles[i].summary.message += (singles[i].summary.message.empty() ? "" : "; ") + evs[j].message;
      singles[i].summary.runs += static_cast<int>(screen.experiments.size() * screen_eval.seeds.size());
      singles[i].summary.core_seconds += evs[j].core_seconds;
      points_of[i].push_back(std::move(p));
    }
    for (std::size_t i = 0; i < singles.size(); ++i) {
      Candidate& c = singles[i];
      if (c.failed) continue;
      const ParameterSpace space = space_of(c);
      c.own.push_back(std::make_unique<EffectResponse>(space.initial_normalised(), screened, std::move(points_of[i]),
                                                       o.staged.response));
      c.responses = {c.own.front().get()};
      c.screened = true;
      if (std::getenv("GRANEVO_DEBUG_STAGED")) {
        for (const auto& t : target.experiments)
          for (double xv : {0.0, 0.25, 0.5, 0.75, 1.0}) {
            std::vector<double> x(static_cast<std::size_t>(c.k), xv);
            const auto ch = c.own.front()->change(t, x);
            std::fprintf(stderr, "[staged] %s %s x=%.2f g:", c.name.c_str(), t.id.c_str(), xv);
            for (Eigen::Index f = 0; f < ch.g.size(); ++f) std::fprintf(stderr, " %.3f(%.3f)", ch.g(f), std::sqrt(ch.var(f)));
            std::fprintf(stderr, "\n");
          }
      }
      c.summary.usable = c.own.front()->usable();
      c.summary.decorrelation = c.own.front()->decorrelation();
      if (!c.summary.usable) continue;
      c.fit = best_response(target, terms(c), o.staged.response);
      summarise_fit(c);
    }
  }

  void summarise_fit(Candidate& c) {
    if (c.effects.size() == 1 && c.k == 1) {
      c.summary.profile_x.clear(), c.summary.profile_gain.clear(), c.summary.profile_sd.clear();
      for (int i = 0; i <= 10; ++i) {
        const ResponseFit f = predict_response(target, terms(c), {{0.1 * i}}, o.staged.response);
        c.summary.profile_x.push_back(0.1 * i);
        c.summary.profile_gain.push_back(f.gain);
        c.summary.profile_sd.push_back(f.gain_sd);
      }
    }
    c.summary.x = c.values_at(c.fit.x);
    c.summary.values = space_of(c).from_normalised(c.summary.x);
    c.summary.predicted_gain = c.fit.gain;
    c.summary.gain_sd = c.fit.gain_sd;
    c.summary.optimistic_gain = c.fit.optimistic_gain;
  }

  // ---- the full design: fit at the predicted best (then corrected), judge on held-out seeds
  EvaluationOptions fit_eval, held_out;
  bool validate = false;

  CalibrationStep step_of(const ModelEvaluation& ev, const std::vector<double>& values, int evaluation, double best) {
    CalibrationStep s;
    s.evaluation = evaluation;
    s.batch = evaluation;
    s.values = values;
    s.ok = ev.ok;
    s.message = ev.message;
    s.core_seconds = ev.core_seconds;
    s.misfit = ev.ok ? ev.comparison.misfit.neg2_log_likelihood : kInf;
    s.stress_rmse_rel = ev.ok ? ev.comparison.stress_rmse_rel : kInf;
    s.best_misfit = std::min(best, s.misfit);
    return s;
  }

  void refine(std::vector<Candidate*> batch, const std::string& stage_name) {
    if (batch.empty()) return;
    for (auto* c : batch) {
      c->refined = true;
      c->calibration.effects.clear();
      for (const auto* e : c->effects) c->calibration.effects.push_back(e->name);
      c->calibration.parameter_names = space_of(*c).names();
      c->calibration.before = d.baseline;
    }
    std::vector<std::vector<double>> xs(batch.size());
    std::vector<ModelEvaluation> best(batch.size());
    std::vector<std::vector<double>> best_x(batch.size());
    std::vector<char> noded(batch.size(), 0);  // a full-design evaluation became a node of its response
    const int rounds = std::max(1, o.staged.refinements);
    for (int round = 0; round < rounds; ++round) {
      std::vector<ModelSpec> models;
      std::vector<std::string> labels;
      std::vector<std::size_t> which;
      for (std::size_t i = 0; i < batch.size(); ++i) {
        Candidate& c = *batch[i];
        std::vector<double> x = c.values_at(c.fit.x);
        if (round > 0) {
          // The prediction corrected by the full-design evaluations so far (single effects with
          // parameters; pairs and switches are evaluated once). One parameter: every
          // evaluation is a node of the response (add_full_design_point), so the next point is
          // the corrected optimum whenever it moved. Several parameters: only the transfer
          // factors are corrected, and only where the evaluation disagreed with the prediction
          // beyond its uncertainty.
          if (c.effects.size() != 1 || c.k == 0 || !best[i].ok || !c.responses.front()->usable()) continue;
          const double observed = d.baseline.comparison.misfit.neg2_log_likelihood - best[i].comparison.misfit.neg2_log_likelihood;
          if (std::FILE* dbg = staged_debug())
            std::fprintf(dbg, "[staged] %s round %d: noded %d, observed gain %.2f, predicted %.2f +- %.2f\n", c.name.c_str(), round,
                         static_cast<int>(noded[i]), observed, c.fit.gain, c.fit.gain_sd);
          if (!noded[i] && std::fabs(observed - c.fit.gain) <= std::max(2.0 * c.fit.gain_sd, 0.1 * std::fabs(c.fit.gain) + 2.0)) continue;
          const ResponseFit f = best_response(target, terms(c), o.staged.response);
          x = c.values_at(f.x);
          double moved = 0.0;
          for (std::size_t k = 0; k < x.size(); ++k) moved = std::max(moved, std::fabs(x[k] - xs[i][k]));
          // A move of 0.03 of the range is worth an evaluation; so is a smaller one (near a
          // bound 0.03 of the range can be half the value: k_t/k_n 0.09 for a true 0.06)
          // where the corrected response expects a gain of more than 2 in -2 ln L over the
          // last point.
          bool worth = moved >= 0.03;
          if (!worth && noded[i] && moved >= 0.005) {
            const ResponseFit here = predict_response(target, terms(c), {xs[i]}, o.staged.response);
            worth = f.gain - here.gain > 2.0;
          }
          if (std::FILE* dbg = staged_debug())
            std::fprintf(dbg, "[staged] %s round %d: noded %d, moved %.4f, next %.4f, predicted gain %.2f (observed %.2f)\n",
                         c.name.c_str(), round, static_cast<int>(noded[i]), moved, x.empty() ? 0.0 : x[0], f.gain, observed);
          if (!worth) continue;
          c.fit = f;
        }
        xs[i] = x;
        models.push_back(model_at(c, x));
        labels.push_back(c.name);
        which.push_back(i);
      }
      if (models.empty()) break;
      const std::vector<ModelEvaluation> evs = evaluate(data, models, fit_eval, stage_name, labels);
      for (std::size_t j = 0; j < evs.size(); ++j) {
        const std::size_t i = which[j];
        Candidate& c = *batch[i];
        const double so_far = best[i].ok ? best[i].comparison.misfit.neg2_log_likelihood : kInf;
        c.calibration.history.push_back(step_of(evs[j], space_of(c).from_normalised(xs[i]),
                                                static_cast<int>(c.calibration.history.size()) + 1, so_far));
        c.calibration.core_seconds += evs[j].core_seconds;
        if (evs[j].ok && evs[j].comparison.misfit.neg2_log_likelihood < so_far) {
          best[i] = evs[j];
          best_x[i] = xs[i];
        }
        if (evs[j].ok && c.effects.size() == 1 && c.k > 0) {
          std::vector<FeatureSamples> observed;
          for (std::size_t e = 0; e < data.experiments.size(); ++e)
            observed.push_back(response_features(data.experiments[e], evs[j].bands[e], fit_eval.comparison.misfit));
          // The transfer factors from the first evaluation; every evaluation of a one-parameter
          // effect then becomes a node in the screening's units of those factors.
          if (!noded[i]) c.own.front()->calibrate_transfer(target, {xs[i]}, {observed});
          if (c.k == 1 && c.own.front()->add_full_design_point(target, xs[i], observed)) noded[i] = 1;
          if (std::FILE* dbg = staged_debug())
            std::fprintf(dbg, "[staged] %s evaluated at %.4f: -2 ln L %.2f, node %s, transfer %.3f / %.3f\n", c.name.c_str(),
                         xs[i].empty() ? 0.0 : xs[i][0], evs[j].comparison.misfit.neg2_log_likelihood, noded[i] ? "added" : "not added",
                         c.own.front()->transfer(true), c.own.front()->transfer(false));
        }
      }
    }
    // Judge the best full-design fit of each on the held-out seeds.
    std::vector<ModelSpec> models;
    std::vector<std::string> labels;
    std::vector<std::size_t> which;
    for (std::size_t i = 0; i < batch.size(); ++i) {
      Candidate& c = *batch[i];
      c.calibration.evaluations = static_cast<int>(c.calibration.history.size());
      if (!best[i].ok) {
        c.failed = true;
        c.fail_message = c.calibration.history.empty() ? "not evaluated" : "the full-design evaluation failed: " + c.calibration.history.back().message;
        c.calibration.message = c.fail_message;
        continue;
      }
      c.calibration.ok = true;
      c.calibration.best_values = space_of(c).from_normalised(best_x[i]);
      c.calibration.model = model_at(c, best_x[i]);
      c.calibration.after = best[i];
      const double gain = d.baseline.comparison.misfit.neg2_log_likelihood - best[i].comparison.misfit.neg2_log_likelihood;
      if (gain <= 0.0) {
        // Its best fit on the full design gains nothing: that (optimistic, in-sample) gain
        // bounds it, no held-out judgement needed.
        c.summary.reason = "its best full-design fit gains nothing (-2 ln L " + fmt("%+.3g", -gain) + " on the fit seeds)";
        c.result.screened_out = true;
        c.result.optimistic_gain = gain;
        continue;
      }
      if (!validate) {
        c.validation = best[i];
        continue;
      }
      models.push_back(c.calibration.model);
      labels.push_back(c.name);
      which.push_back(i);
    }
    const std::vector<ModelEvaluation> evs = evaluate(data, models, held_out, "validate", labels);
    for (std::size_t j = 0; j < evs.size(); ++j) {
      Candidate& c = *batch[which[j]];
      c.validation = evs[j];
      if (!evs[j].ok) {
        c.failed = true;
        c.fail_message = "the fitted model failed on the validation seeds: " + evs[j].message;
        c.calibration.ok = false;
        c.calibration.message = c.fail_message;
      }
    }
  }

  // The model-discrepancy scale a candidate would face if its optimistic bound came true: the
  // smaller of the current one and its own predicted chi2 per degree of freedom (a candidate
  // that explains the data would leave no discrepancy).
  double optimistic_dispersion(const Candidate& c) const {
    if (!o.selection.model_discrepancy) return 1.0;
    const double chi2 = std::max(0.0, target.base_chi2() - c.fit.optimistic_gain);
    const int dof = std::max(1, n_bins - c.k);
    const double own = chi_square_survival(chi2, dof) < o.selection.fit_alpha ? std::max(1.0, chi2 / dof) : 1.0;
    return std::min(dispersion(), own);
  }
  double bound_of(const Candidate& c) const { return c.fit.optimistic_gain / optimistic_dispersion(c) - c.charge; }

  // Criterion gain of a judged candidate, scaled by the current model-discrepancy estimate.
  double dispersion() const {
    const FitSummary& b = validate ? summarize(d.validation_baseline.comparison) : summarize(d.baseline.comparison);
    double ratio = b.chi2 / std::max(1, b.n_bins), chi2 = b.chi2;
    int dof = std::max(1, b.n_bins);
    auto consider = [&](const Candidate& c) {
      if (!(c.refined && !c.failed && !c.result.screened_out && c.validation.ok)) return;
      const int k = std::max(1, b.n_bins - c.k);
      if (c.validation.comparison.misfit.chi2 / k < ratio)
        ratio = c.validation.comparison.misfit.chi2 / k, chi2 = c.validation.comparison.misfit.chi2, dof = k;
    };
    for (const auto& c : singles) consider(c);
    for (const auto& c : pairs) consider(c);
    return o.selection.model_discrepancy && chi_square_survival(chi2, dof) < o.selection.fit_alpha ? std::max(1.0, ratio) : 1.0;
  }
  double judged_delta(const Candidate& c, double disp) const {
    const double before = (validate ? d.validation_baseline : d.baseline).comparison.misfit.neg2_log_likelihood;
    return (before - c.validation.comparison.misfit.neg2_log_likelihood) / disp - c.charge;
  }
  double best_judged(const std::vector<Candidate>& list, double disp) const {
    double best = -kInf;
    for (const auto& c : list)
      if (c.refined && !c.failed && !c.result.screened_out && c.validation.ok) best = std::max(best, judged_delta(c, disp));
    return best;
  }

  // Refines, best bound first, every candidate whose bound can still change the verdict: reach
  // the resolve threshold, or come within the runner-up margin of the best judged so far.
  // The candidates still to refine, largest bound first.
  std::vector<Candidate*> by_bound(std::vector<Candidate>& list) const {
    std::vector<Candidate*> order;
    for (auto& c : list)
      if (!c.failed && c.summary.usable && !c.refined) order.push_back(&c);
    std::stable_sort(order.begin(), order.end(), [&](const Candidate* a, const Candidate* b) { return bound_of(*a) > bound_of(*b); });
    return order;
  }
  // What a candidate's bound must reach to be worth refining, given the best judged so far:
  // the resolve threshold, or once something is resolved, the runner-up margin below it.
  double needed(double best) const {
    return best >= o.selection.resolve_threshold ? best - o.selection.runner_up_margin : o.selection.resolve_threshold;
  }

  void refine_loop(std::vector<Candidate>& list, const std::string& stage_name, int limit) {
    const std::vector<Candidate*> order = by_bound(list);
    int refined = 0;
    for (std::size_t at = 0; at < order.size(); ++at) {
      Candidate& c = *order[at];
      const double disp = dispersion();
      const double best = std::max(best_judged(singles, disp), best_judged(pairs, disp));
      const double need = needed(best);
      const double bound = bound_of(c);
      if (bound < need) {
        for (std::size_t rest = at; rest < order.size(); ++rest) {
          Candidate& r = *order[rest];
          const double b = bound_of(r);
          r.summary.reason = "stopped at screening: it could gain at most " + fmt("%.3g", b) + " after its charge, " +
                             (best >= o.selection.resolve_threshold
                                  ? "not within the margin of the best judged candidate (" + fmt("%.3g", best) + " - " +
                                        fmt("%.3g", o.selection.runner_up_margin) + ")"
                                  : "below the resolve threshold " + fmt("%.3g", o.selection.resolve_threshold));
        }
        return;
      }
      if (limit > 0 && refined >= limit) {
        for (std::size_t rest = at; rest < order.size(); ++rest)
          order[rest]->summary.reason = "not refined: the limit of " + std::to_string(limit) + " refined candidates was reached";
        return;
      }
      c.summary.reason = "refined: it could gain up to " + fmt("%.3g", bound) + " after its charge (needed " +
                         fmt("%.3g", need) + ")";
      if (o.on_candidate) o.on_candidate(c.name, ++refined, static_cast<int>(order.size()));
      else ++refined;
      refine({&c}, stage_name);
    }
  }

  // ---- the forecast after screening (DiagnosisForecast): refine_loop's stopping rule run on
  // the screening's predictions.
  void make_forecast() {
    DiagnosisForecast& f = d.forecast;
    f.made = true;
    f.runs_done = d.runs;
    f.core_seconds_done = d.core_seconds;
    const StageRecord* b = nullptr;
    for (const auto& st : d.stages)
      if (st.name == "base") b = &st;
    const double per_run = b && b->runs > 0 ? b->core_seconds / b->runs : 0.0;
    const int E = static_cast<int>(data.experiments.size());
    const int K = static_cast<int>(fit_eval.seeds.size()), V = validate ? static_cast<int>(held_out.seeds.size()) : 0;
    if (o.run_cost && b) {
      const double p = evaluation_cost(data, base, K, o.run_cost);
      if (p > 0.0 && b->core_seconds > 0.0) f.cost_correction = b->core_seconds / p;
    }
    auto add = [&](const ModelSpec& m, int evaluations) {
      const int runs = evaluations * E * K + (V > 0 ? E * V : 0);
      f.runs += runs;
      if (o.run_cost) {
        f.core_seconds += f.cost_correction * evaluation_cost(data, m, evaluations * K + V, o.run_cost);
      } else {
        f.core_seconds += per_run * runs;
      }
    };
    double best = -kInf;
    const Candidate* leader = nullptr;
    for (Candidate* c : by_bound(singles)) {
      if (bound_of(*c) < needed(best)) break;
      if (o.staged.max_refined > 0 && static_cast<int>(f.refined.size()) >= o.staged.max_refined) break;
      f.refined.push_back(c->name);
      const int evaluations = c->effects.size() == 1 && c->k == 1 ? std::min(2, std::max(1, o.staged.refinements)) : 1;
      add(model_at(*c, c->values_at(c->fit.x)), evaluations);
      const double judged = c->fit.gain / optimistic_dispersion(*c) - c->charge;
      if (judged > best) best = judged, leader = c;
    }
    f.pairs = o.staged.forward && o.staged.max_pairs > 0 && best < o.selection.resolve_threshold && leader;
    if (f.pairs) add(model_at(*leader, leader->values_at(leader->fit.x)), 1);  // one pair, costed as its first effect
    f.runs += f.runs_done;
    f.core_seconds += f.core_seconds_done;
    if (o.on_forecast) o.on_forecast(f);
  }

  // ---- pairs (forward selection)
  void forward_step() {
    const Candidate* best = nullptr;
    const double disp = dispersion();
    for (const auto& c : singles)
      if (c.refined && !c.failed && !c.result.screened_out && c.validation.ok && (!best || judged_delta(c, disp) > judged_delta(*best, disp)))
        best = &c;
    if (!best) {
      for (const auto& c : singles)
        if (c.summary.usable && !c.failed && (!best || c.fit.gain - c.charge > best->fit.gain - best->charge)) best = &c;
    }
    if (!best || best->effects.size() != 1 || !best->summary.usable) return;
    const ResponseFit alone = best_response(target, terms(*best), o.staged.response);
    for (const auto& c : singles) {
      if (&c == best || c.failed || !c.summary.usable) continue;
      Candidate p;
      p.effects = {best->effects.front(), c.effects.front()};
      p.name = best->name + "+" + c.name;
      p.k = best->k + c.k;
      p.charge = information_criterion(0.0, p.k, n_bins, o.selection.criterion);
      p.responses = {best->responses.front(), c.responses.front()};
      p.screened = true;
      p.summary.effect = p.name;
      p.summary.usable = true;
      p.summary.charge = p.charge;
      p.fit = best_response(target, terms(p), o.staged.response);
      summarise_fit(p);
      // The pair must be able to beat its first effect alone by the resolve threshold.
      const double need = (alone.gain - best->charge) + o.selection.resolve_threshold;
      if (p.fit.optimistic_gain - p.charge < need) {
        p.summary.reason = "stopped at screening: with " + best->name + " it could gain at most " +
                           fmt("%.3g", p.fit.optimistic_gain - p.charge) + " after its charge, not " +
                           fmt("%.3g", o.selection.resolve_threshold) + " more than " + best->name + " alone (" +
                           fmt("%.3g", alone.gain - best->charge) + ")";
        p.summary.usable = false;  // not refined
      }
      pairs.push_back(std::move(p));
    }
    for (auto& p : pairs) p.summary.usable = p.summary.reason.empty();
    refine_loop(pairs, "pairs", o.staged.max_pairs);
  }

  // ---- results
  CandidateFit to_fit(const Candidate& c) const {
    CandidateFit f;
    f.effect = c.name;
    for (const auto* e : c.effects) {
      f.effects.push_back(e->name);
      f.signatures.insert(f.signatures.end(), e->signatures.begin(), e->signatures.end());
    }
    f.n_parameters = c.k;
    if (c.failed) {
      f.ok = false;
      f.message = c.fail_message.empty() ? c.summary.message : c.fail_message;
      return f;
    }
    if (c.refined && !c.result.screened_out) {
      f.after = summarize(c.validation.comparison);
      f.remaining_failures =
          remaining_failures(locate_failures(c.validation.comparison, experiment_features(data), o.locate), o.selection);
      const ParameterSpace space = space_of(c);
      for (const auto& s : space.settings(c.calibration.best_values))
        for (const auto& [k, v] : s.parameters) f.parameters[c.effects.size() > 1 ? s.effect + "." + k : k] = v;
      f.at_range_edge = space.at_range_edge(c.calibration.best_values);
      return f;
    }
    if (!c.summary.usable && !c.refined) {
      f.ok = false;
      f.message = c.summary.message.empty() ? "no screening evaluation succeeded" : "screening failed: " + c.summary.message;
      if (!c.summary.reason.empty()) {  // a pair stopped by its bound
        f.ok = true;
        f.screened_out = true;
        f.optimistic_gain = c.fit.optimistic_gain;
        f.message = c.summary.reason;
      }
      return f;
    }
    f.screened_out = true;
    // The bound as the stopping rule saw it (scaled by the optimistic model discrepancy),
    // in -2 ln L before the charge.
    f.optimistic_gain = c.result.screened_out ? c.result.optimistic_gain : bound_of(c) + c.charge;
    f.message = c.summary.reason;
    const ParameterSpace space = space_of(c);
    if (!c.summary.values.empty())
      for (const auto& s : space.settings(c.summary.values))
        for (const auto& [k, v] : s.parameters) f.parameters[c.effects.size() > 1 ? s.effect + "." + k : k] = v;
    return f;
  }
};

}  // namespace

Diagnosis diagnose_staged(ExperimentSimulator& simulator, const Dataset& dataset, const ModelSpec& base,
                          const std::vector<EffectDescription>& candidates, const DiagnosisOptions& options) {
  Diagnosis d;
  d.strategy = DiagnosisStrategy::Staged;
  Staged s(simulator, dataset, base, options, d);
  d.baseline = s.evaluate_one(dataset, base, options.calibration.evaluation, "base", "");
  if (!d.baseline.ok) {
    d.message = "the base model failed: " + d.baseline.message;
    return d;
  }
  d.failures = locate_failures(d.baseline.comparison, experiment_features(dataset), options.locate);
  s.n_bins = d.baseline.comparison.misfit.n_bins;
  s.validate = !options.validation_seeds.empty();
  s.fit_eval = options.calibration.evaluation;
  if (options.calibration.noise_from_base) s.fit_eval.reference_noise = std::make_shared<const NoiseModel>(d.baseline.comparison.noise);
  s.held_out = s.fit_eval;
  if (s.validate) {
    d.validation_seeds = options.validation_seeds;
    s.held_out.seeds = options.validation_seeds;
    s.held_out.min_replicates = std::min<int>(s.held_out.min_replicates, static_cast<int>(s.held_out.seeds.size()));
    s.held_out.reference_noise.reset();
    d.validation_baseline = s.evaluate_one(dataset, base, s.held_out, "base_held_out", "");
    if (!d.validation_baseline.ok) {
      d.message = "the base model failed on the validation seeds: " + d.validation_baseline.message;
      return d;
    }
    if (options.calibration.noise_from_base)
      s.held_out.reference_noise = std::make_shared<const NoiseModel>(d.validation_baseline.comparison.noise);
  }
  s.make_target();
  s.make_screening_design(candidates);
  s.screen_base();
  s.screen_candidates(candidates);
  if (!s.screening_ok) {
    // No screening: every candidate goes to the full design (the bound is unknown).
    for (auto& c : s.singles)
      if (!c.failed) {
        c.summary.usable = true;
        c.fit.x.clear();
        for (const auto* e : c.effects) c.fit.x.push_back(ParameterSpace({*e}).initial_normalised());
        for (auto& xi : c.fit.x)
          for (auto& v : xi) v = v <= 0.02 ? 0.5 : v >= 0.98 ? 0.5 : (v < 0.5 ? 0.75 : 0.25);
        c.fit.optimistic_gain = kInf;
        c.own.push_back(std::make_unique<EffectResponse>(ParameterSpace({*c.effects.front()}).initial_normalised(),
                                                         std::vector<ScreenedExperiment>{}, std::vector<ScreeningPoint>{}));
        c.responses = {c.own.front().get()};
      }
  }
  if (s.screening_ok) s.make_forecast();
  s.refine_loop(s.singles, "refine", options.staged.max_refined);

  // The verdict on the single effects decides whether pairs are tried.
  const FitSummary before = summarize(s.validate ? d.validation_baseline.comparison : d.baseline.comparison);
  const DataCoverage cov = coverage(dataset, options.selection);
  std::vector<CandidateFit> fits;
  for (const auto& c : s.singles) fits.push_back(s.to_fit(c));
  Selection single = select_effect(before, fits, cov, options.selection);
  if (options.staged.forward && s.screening_ok && !single.verdict.resolved) {
    s.forward_step();
    for (const auto& p : s.pairs) fits.push_back(s.to_fit(p));
    d.selection = select_effect(before, fits, cov, options.selection);
  } else {
    d.selection = std::move(single);
  }

  for (auto* list : {&s.singles, &s.pairs})
    for (auto& c : *list) {
      if (c.calibration.effects.empty()) {
        for (const auto* e : c.effects) c.calibration.effects.push_back(e->name);
        c.calibration.parameter_names = s.space_of(c).names();
        c.calibration.message = c.failed ? c.fail_message : c.summary.reason.empty() ? c.summary.message : c.summary.reason;
      }
      c.summary.refined = c.refined;
      d.screening.push_back(c.summary);
      d.calibrations.push_back(std::move(c.calibration));
      if (s.validate) d.validations.push_back(std::move(c.validation));
    }
  d.ok = true;
  return d;
}

}  // namespace granevo::calibration::detail

namespace granevo::calibration {

void StagedOptions::validate() const {
  screening.validate();
  if (refinements < 1 || refinements > 10)
    throw InputError("staged.refinements", "must be in [1, 10]", std::to_string(refinements));
  if (max_refined < 0) throw InputError("staged.max_refined", "must be >= 0 (0: no limit)", std::to_string(max_refined));
  if (max_pairs < 0) throw InputError("staged.max_pairs", "must be >= 0", std::to_string(max_pairs));
  if (!(response.model_error >= 0.0 && response.model_error < 10.0))
    throw InputError("staged.response.model_error", "must be in [0, 10)", to_message(response.model_error));
  if (!(response.bound_sigmas >= 0.0 && response.bound_sigmas <= 10.0))
    throw InputError("staged.response.bound_sigmas", "must be in [0, 10]", to_message(response.bound_sigmas));
}

namespace {

// Wall time of `evaluations` evaluations of `runs_each` runs costing `core` core-seconds in
// all, each evaluation a batch that at most `concurrency` runs share.
double batch_wall(double core, int evaluations, int runs_each, int concurrency) {
  if (evaluations <= 0 || runs_each <= 0) return 0.0;
  return core / std::max(1, std::min(concurrency, runs_each * evaluations));
}

}  // namespace

DiagnosisPlan plan_diagnosis(ExperimentSimulator& sim, const Dataset& data, const ModelSpec& base,
                             const std::vector<EffectDescription>& candidates, const DiagnosisOptions& o,
                             const RunCostModel& cost, int concurrency) {
  o.validate();
  if (!cost) throw InputError("plan_diagnosis.cost", "must be set", "an empty cost model");
  DiagnosisPlan plan;
  plan.strategy = o.strategy;
  plan.concurrency = std::max(1, concurrency);
  const int E = static_cast<int>(data.experiments.size());
  const int K = static_cast<int>(o.calibration.evaluation.seeds.size());
  const int V = static_cast<int>(o.validation_seeds.size());
  auto add = [&](PlannedStage st, int runs_each) {
    const int evaluations_exp = runs_each > 0 ? st.runs / runs_each : 0, evaluations_max = runs_each > 0 ? st.runs_max / runs_each : 0;
    st.wall_seconds = batch_wall(st.core_seconds, evaluations_exp, runs_each, plan.concurrency);
    st.wall_seconds_max = batch_wall(st.core_seconds_max, evaluations_max, runs_each, plan.concurrency);
    plan.runs += st.runs;
    plan.runs_max += st.runs_max;
    plan.core_seconds += st.core_seconds;
    plan.core_seconds_max += st.core_seconds_max;
    plan.wall_seconds += st.wall_seconds;
    plan.wall_seconds_max += st.wall_seconds_max;
    plan.stages.push_back(std::move(st));
  };
  std::vector<std::pair<std::string, double>> items;
  const double base_cost = detail::evaluation_cost(data, base, 1, cost);  // one seed of every experiment
  add({"base", "the base model on " + std::to_string(K) + " fit seeds", E * K, E * K, 0, K * base_cost, K * base_cost}, E * K);
  items.push_back({"base model, fit seeds", K * base_cost});
  if (V > 0) {
    add({"base_held_out", "the base model on " + std::to_string(V) + " held-out seeds", E * V, E * V, 0, V * base_cost,
         V * base_cost},
        E * V);
    items.push_back({"base model, held-out seeds", V * base_cost});
  }
  // The cost of one full-design evaluation of a candidate, at its middle value.
  auto candidate_cost = [&](const EffectDescription& e, int seeds) {
    std::vector<double> mid(e.parameters.size(), 0.5);
    return detail::evaluation_cost(data, detail::with_effect_at(base, e, mid), seeds, cost);
  };
  const int n = static_cast<int>(candidates.size());
  if (o.strategy == DiagnosisStrategy::Exhaustive) {
    PlannedStage cal{"calibrate", std::to_string(n) + " candidates x up to " + std::to_string(o.calibration.budget) +
                                      " evaluations on the fit seeds (the first, the effect off, is the base model's)", 0, 0, 0, 0, 0};
    PlannedStage val{"validate", "every fitted candidate on the held-out seeds", 0, 0, 0, 0, 0};
    for (const auto& e : candidates) {
      const int evals = e.parameters.empty() ? 1 : o.calibration.budget;
      const double c = candidate_cost(e, K);
      cal.runs += evals * E * K, cal.cached_runs += e.parameters.empty() ? 0 : E * K;
      cal.core_seconds += (evals - (e.parameters.empty() ? 0 : 1)) * c;
      items.push_back({"calibrate " + e.name, (evals - (e.parameters.empty() ? 0 : 1)) * c});
      if (V > 0) {
        val.runs += E * V;
        val.core_seconds += candidate_cost(e, V);
      }
    }
    cal.runs_max = cal.runs, cal.core_seconds_max = cal.core_seconds;
    val.runs_max = val.runs, val.core_seconds_max = val.core_seconds;
    add(cal, E * K);
    if (V > 0) add(val, E * V);
  } else {
    const Dataset screen = detail::screening_dataset(sim, data, base, o.staged.screening,
                                                     detail::screened_models(base, candidates, o.staged.screening.points),
                                                     &plan.screening_design);
    const int S = static_cast<int>(screen.experiments.size());
    const int Ks = std::max(1, std::min(o.staged.screening.seeds, K));
    bool same_as_full = true;  // screening packings identical to the base's: cache hits
    for (const auto& e : screen.experiments) same_as_full = same_as_full && e.n_particles == data.experiment(e.id).n_particles;
    const double screen_base = detail::evaluation_cost(screen, base, Ks, cost);
    add({"screening_base", "the base model on the screening design (" + std::to_string(S) + " experiments x " +
                               std::to_string(Ks) + " seeds" + (same_as_full ? ", the fit seeds' packings: cached)" : ")"),
         S * Ks, S * Ks, same_as_full ? S * Ks : 0, same_as_full ? 0.0 : screen_base, same_as_full ? 0.0 : screen_base},
        S * Ks);
    PlannedStage sc{"screening", std::to_string(n) + " candidates at " + std::to_string(o.staged.screening.points) +
                                     " values per parameter on the screening design", 0, 0, 0, 0, 0};
    std::vector<std::pair<double, const EffectDescription*>> refine_cost;
    for (const auto& e : candidates) {
      const ParameterSpace space({e});
      double c = 0.0;
      const auto points = e.parameters.empty() ? std::vector<std::vector<double>>{{}} : [&] {
        std::vector<std::vector<double>> pts;
        for (std::size_t i = 0; i < e.parameters.size(); ++i)
          for (int k = 0; k < o.staged.screening.points; ++k) pts.push_back(std::vector<double>(e.parameters.size(), k == 0 ? 1.0 : 0.5));
        return pts;
      }();
      for (const auto& x : points) c += detail::evaluation_cost(screen, detail::with_effect_at(base, e, x), Ks, cost);
      sc.runs += static_cast<int>(points.size()) * S * Ks;
      sc.core_seconds += c;
      items.push_back({"screen " + e.name, c});
      refine_cost.push_back({candidate_cost(e, K), &e});
    }
    sc.runs_max = sc.runs, sc.core_seconds_max = sc.core_seconds;
    add(sc, S * Ks);
    // Refinement: expected two candidates (the most expensive two, to be safe), at most all.
    std::sort(refine_cost.begin(), refine_cost.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
    const int R = o.staged.refinements;
    const int expected = std::min<int>(2, n), at_most = o.staged.max_refined > 0 ? std::min(n, o.staged.max_refined) : n;
    PlannedStage rf{"refine", "candidates whose bound can decide the verdict, on the fit seeds: up to " + std::to_string(R) +
                                  " evaluations each for one parameter (the response corrected by each), 1 for more (" +
                                  std::to_string(R) + " when the first misses the prediction); expected " +
                                  std::to_string(expected) + " candidates, at most " + std::to_string(at_most) + ")",
                    0, 0, 0, 0, 0};
    PlannedStage val{"validate", "the refined candidates on the held-out seeds", 0, 0, 0, 0, 0};
    for (int i = 0; i < n; ++i) {
      const double c = refine_cost[static_cast<std::size_t>(i)].first;
      const EffectDescription& e = *refine_cost[static_cast<std::size_t>(i)].second;
      const int evals = e.parameters.empty() ? 1 : R;
      const double cv = V > 0 ? candidate_cost(e, V) : 0.0;
      // One parameter: the corrected optimum usually moves, so every evaluation is expected.
      const int expected_evals = e.parameters.size() == 1 ? R : 1;
      if (i < expected) {
        rf.runs += expected_evals * E * K, rf.core_seconds += expected_evals * c;
        val.runs += V > 0 ? E * V : 0, val.core_seconds += cv;
        items.push_back({"refine " + e.name + " (if refined)", expected_evals * c + cv});
      }
      if (i < at_most) {
        rf.runs_max += evals * E * K, rf.core_seconds_max += evals * c;
        val.runs_max += V > 0 ? E * V : 0, val.core_seconds_max += cv;
      }
    }
    add(rf, E * K);
    if (V > 0) add(val, E * V);
    if (o.staged.forward && n >= 2 && o.staged.max_pairs > 0) {
      const double c = refine_cost.front().first;
      const double cv = V > 0 ? c * V / std::max(1, K) : 0.0;
      const int per = E * K + (V > 0 ? E * V : 0);
      add({"pairs", "the best effect plus each other, when no single effect explains the data (expected 1, at most " +
                        std::to_string(o.staged.max_pairs) + " refined)",
           per, o.staged.max_pairs * per, 0, c + cv, o.staged.max_pairs * (c + cv)},
          E * K);
    }
  }
  std::sort(items.begin(), items.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
  items.resize(std::min<std::size_t>(items.size(), 5));
  plan.largest = items;
  return plan;
}

nlohmann::json to_json(const DiagnosisPlan& p) {
  nlohmann::json stages = nlohmann::json::array();
  for (const auto& s : p.stages)
    stages.push_back({{"name", s.name},
                      {"note", s.note},
                      {"runs", s.runs},
                      {"runs_max", s.runs_max},
                      {"cached_runs", s.cached_runs},
                      {"core_hours", s.core_seconds / 3600.0},
                      {"core_hours_max", s.core_seconds_max / 3600.0},
                      {"wall_hours", s.wall_seconds / 3600.0},
                      {"wall_hours_max", s.wall_seconds_max / 3600.0}});
  nlohmann::json largest = nlohmann::json::array();
  for (const auto& [what, c] : p.largest) largest.push_back({{"what", what}, {"core_hours", c / 3600.0}});
  return {{"strategy", to_string(p.strategy)},
          {"concurrency", p.concurrency},
          {"runs", p.runs},
          {"runs_max", p.runs_max},
          {"core_hours", p.core_seconds / 3600.0},
          {"core_hours_max", p.core_seconds_max / 3600.0},
          {"wall_hours", p.wall_seconds / 3600.0},
          {"wall_hours_max", p.wall_seconds_max / 3600.0},
          {"stages", stages},
          {"largest", largest},
          {"screening_design", p.screening_design}};
}

std::string plan_text(const DiagnosisPlan& p) {
  auto hours = [](double s) {
    char b[48];
    if (s < 3600.0) std::snprintf(b, sizeof b, "%.1f min", s / 60.0);
    else std::snprintf(b, sizeof b, "%.2f h", s / 3600.0);
    return std::string(b);
  };
  char line[256];
  std::string out = "plan (" + to_string(p.strategy) + " diagnosis, " + std::to_string(p.concurrency) + " runs at a time):\n";
  for (const auto& s : p.stages) {
    // The note is appended as a string: a fixed buffer cut long notes and their newline.
    std::snprintf(line, sizeof line, "  %-15s %5d runs%s, %.3f core-h%s, wall %s   ", s.name.c_str(), s.runs,
                  s.runs_max != s.runs ? (" (<= " + std::to_string(s.runs_max) + ")").c_str() : "", s.core_seconds / 3600.0,
                  s.core_seconds_max != s.core_seconds ? (" (<= " + std::to_string(s.core_seconds_max / 3600.0).substr(0, 5) + ")").c_str() : "",
                  hours(s.wall_seconds).c_str());
    out += line + s.note + "\n";
  }
  std::snprintf(line, sizeof line, "  total: %d runs (at most %d), %.3f core-hours (at most %.3f), wall %s (at most %s)\n", p.runs,
                p.runs_max, p.core_seconds / 3600.0, p.core_seconds_max / 3600.0, hours(p.wall_seconds).c_str(),
                hours(p.wall_seconds_max).c_str());
  out += line;
  if (!p.largest.empty()) {
    out += "  largest costs:";
    for (const auto& [what, c] : p.largest) {
      std::snprintf(line, sizeof line, " %s %.3f core-h;", what.c_str(), c / 3600.0);
      out += line;
    }
    out += "\n";
  }
  return out;
}

}  // namespace granevo::calibration
