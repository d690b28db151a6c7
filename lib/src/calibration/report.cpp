#include "granevo/calibration/report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>

#include "granevo/calibration/preparation.hpp"
#include "granevo/calibration/selection.hpp"
#include "text.hpp"

namespace granevo::calibration {

using nlohmann::json;

namespace {

std::string fmt(double v, int digits = 3) {
  if (!std::isfinite(v)) return "-";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", digits, v);
  return buf;
}

std::string pct(double v, int decimals = 1) {
  if (!std::isfinite(v)) return "-";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f %%", decimals, 100.0 * v);
  return buf;
}

std::string signed_pct(const std::optional<double>& v) {
  if (!v || !std::isfinite(*v)) return "-";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%+.1f %%", 100.0 * *v);
  return buf;
}

std::string kpa(double v) { return fmt(v / 1e3, 4) + " kPa"; }

json opt(const std::optional<double>& v) { return v && std::isfinite(*v) ? json(*v) : json(nullptr); }

std::string values_text(const std::map<std::string, double>& parameters) {
  std::string s;
  for (const auto& [k, v] : parameters) s += (s.empty() ? "" : ", ") + k + " = " + fmt(v, 4);
  return s;
}

// Per experiment: the fit in one phrase.
std::string fit_phrase(const Misfit& m) {
  if (!m.noise_known) return "noise unknown";
  return m.p_value >= 0.01 ? "within noise" : "beyond noise";
}

std::string failures_section(const FailureReport& f, const DatasetComparison& c) {
  std::ostringstream out;
  out << "## Where the model fails\n\n";
  if (!f.experiments.empty()) {
    out << "Experiments, worst first (stress error relative to the RMS measured deviator; chi2 per misfit bin ~1 "
           "means within the seed and measurement noise):\n\n";
    int rank = 0;
    for (const auto& e : f.experiments) {
      out << ++rank << ". " << e.id << ": " << pct(e.stress_rmse_rel) << ", chi2/bin " << fmt(e.chi2_per_bin) << ", p = "
          << fmt(e.p_value, 2) << (e.p_value < 0.01 ? " (beyond noise)" : " (within noise)") << "\n";
    }
    out << "\n";
  }
  if (!f.regimes.empty()) {
    out << "Regimes (experiment x strain window), worst first:\n\n| rank | experiment | window | stress error | bias |\n|---|---|---|---|---|\n";
    int rank = 0;
    for (const auto& r : f.regimes) {
      if (rank >= 8) break;
      out << "| " << ++rank << " | " << r.id << " | " << r.window << " | " << pct(r.stress_rmse_rel) << " | "
          << signed_pct(r.stress_bias_rel) << " |\n";
    }
    out << "\n";
  }
  out << "Systematic trends (signed residuals, simulated - measured, against confining pressure, shape descriptors "
         "and strain level; Holm-adjusted at 5 %):\n\n";
  if (f.statements.empty()) {
    out << "- none significant: the residuals show no trend with pressure, shape or strain level that the noise "
           "cannot explain.\n";
  } else {
    for (const auto& s : f.statements) out << "- " << s << "\n";
  }
  // The strongest non-significant trends, so a reader sees what was tested.
  int shown = 0;
  for (const auto& t : f.trends) {
    if (t.significant || shown >= 3) continue;
    if (shown == 0) out << "\nStrongest trends that are not significant:\n\n";
    out << "- " << t.statement << "\n";
    ++shown;
  }
  if (!f.collinear.empty()) {
    out << "\nCollinear features (a trend on one cannot be told from a trend on the other):";
    for (const auto& x : f.collinear) out << " " << x.feature_a << " ~ " << x.feature_b << " (r = " << fmt(x.r, 2) << ");";
    out << "\n";
  }
  const NoiseBudget& n = c.misfit.noise;
  out << "\nNoise budget of the misfit (share of the variance): simulation seeds " << pct(n.simulation_seeds, 0)
      << ", measured sample's own packing scatter " << pct(n.measured_sample, 0) << ", measurement " << pct(n.measurement, 0)
      << ".\n";
  return out.str();
}

}  // namespace

// Per experiment: how the packings were prepared and what they reached (comparison.json).
json preparation_json(const Dataset& dataset, const ModelEvaluation& ev) {
  json experiments = json::array();
  for (std::size_t i = 0; i < dataset.experiments.size(); ++i) {
    const Experiment& e = dataset.experiments[i];
    json x = {{"id", e.id}};
    if (e.initial_density) {
      x["measured"] = e.initial_density->packing_fraction();
      x["measured_uncertainty"] = e.initial_density->packing_fraction_uncertainty();
    }
    if (i < ev.preparation.size() && ev.preparation[i]) {
      const PreparationOutcome& o = *ev.preparation[i];
      x["method"] = o.method;
      x["packing_friction"] = o.packing_friction;
      if (o.method == "matched") {
        x["target"] = opt(o.target);
        x["status"] = o.search.status;
        x["message"] = o.search.message;
        x["expected_packing_fraction"] = opt(o.search.packing_fraction);
        x["new_probes"] = o.reused ? 0 : o.search.new_probes;
        x["probe_core_seconds"] = o.reused ? 0.0 : o.search.core_seconds;
        x["from_base_model"] = o.from_base_model;
        x["curve"] = to_json(o.search.curve);
      }
    }
    if (ev.ok && i < ev.comparison.experiments.size()) {
      const PackingComparison& p = ev.comparison.experiments[i].packing;
      x["simulated_mean"] = p.simulated.n ? json(p.simulated.mean) : json(nullptr);
      x["simulated_sd"] = p.simulated.n >= 2 ? json(p.simulated.sd) : json(nullptr);
      json per_run = json::array();
      for (const auto& r : ev.bands[i].replicates) per_run.push_back(opt(r.initial_packing_fraction));
      x["simulated_per_run"] = per_run;
      x["z"] = opt(p.z);
      x["differs"] = p.differs;
    }
    experiments.push_back(x);
  }
  json j = {{"experiments", experiments}};
  if (ev.ok) {
    j["check"] = to_json(ev.comparison.preparation);
    j["statement"] = ev.comparison.preparation.statement;
  }
  return j;
}

// "Initial state" section of report.md: first, because it changes how the rest reads.
std::string preparation_section(const Dataset& dataset, const ModelEvaluation& ev) {
  bool measured = false, matched = false;
  for (const auto& e : dataset.experiments) measured = measured || e.initial_density.has_value();
  for (const auto& o : ev.preparation) matched = matched || (o && o->method == "matched");
  if (!measured && !matched) {
    double lo = 1.0, hi = 0.0;
    for (const auto& e : ev.comparison.experiments)
      if (e.packing.simulated.n) lo = std::min(lo, e.packing.simulated.mean), hi = std::max(hi, e.packing.simulated.mean);
    if (!(hi > 0.0)) return "";
    return "## Initial state (sample preparation)\n\nThe dataset gives no initial packing fraction; the simulated packings start "
           "at phi " + fmt(lo, 3) + "-" + fmt(hi, 3) + ". Give `initial_packing_fraction` (solid volume / sample volume at the "
           "start of shear) to check that the samples start where the measured ones did (docs/calibration.md, section 5a).\n\n";
  }
  std::ostringstream out;
  out << "## Initial state (sample preparation)\n\n";
  const PreparationCheck& check = ev.comparison.preparation;
  if (!check.statement.empty()) out << "**" << check.statement << ".**\n\n";
  out << "Packing fraction phi = solid volume of the grains / sample volume at the start of shear (the simulation: the "
         "lateral 12-gon's area x height after consolidation). Simulated: mean +- seed-to-seed sd over the runs; z = "
         "(simulated - measured) / sqrt(sd^2 (1/K + c) + u^2).\n\n";
  out << "| experiment | measured phi | simulated phi | z | preparation | packing friction | probes |\n|---|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < dataset.experiments.size(); ++i) {
    const Experiment& e = dataset.experiments[i];
    out << "| " << e.id << " | ";
    if (e.initial_density) out << fmt(e.initial_density->packing_fraction(), 4) << " +- " << fmt(e.initial_density->packing_fraction_uncertainty(), 2);
    else out << "-";
    out << " | ";
    const PackingComparison* p = i < ev.comparison.experiments.size() ? &ev.comparison.experiments[i].packing : nullptr;
    if (p && p->simulated.n) out << fmt(p->simulated.mean, 4) << " +- " << fmt(p->pooled_sd.value_or(p->simulated.sd), 2);
    else out << "-";
    out << " | " << (p && p->z ? fmt(*p->z, 3) + (p->differs ? " (differs)" : "") : std::string("-")) << " | ";
    const auto& o = i < ev.preparation.size() ? ev.preparation[i] : std::nullopt;
    if (o && o->method == "matched")
      out << "matched to " << fmt(o->target.value_or(0.0), 4) << " (" << o->search.status << ")";
    else
      out << "fixed";
    out << " | " << (o ? fmt(o->packing_friction, 4) : std::string("-")) << " | "
        << (o && o->method == "matched" ? (o->reused ? std::string("known") : std::to_string(o->search.new_probes)) : std::string("-"))
        << " |\n";
  }
  out << "\n";
  for (std::size_t i = 0; i < ev.preparation.size() && i < dataset.experiments.size(); ++i)
    if (const auto& o = ev.preparation[i]; o && o->method == "matched" && !o->search.message.empty())
      out << "- " << dataset.experiments[i].id << ": " << o->search.message << "\n";
  return out.str();
}

// The unload-reload cycles: measured vs simulated modulus per cycle.
std::string cycles_section(const DatasetComparison& c) {
  bool any = false;
  for (const auto& e : c.experiments) any = any || !e.cycles.empty();
  if (!any) return "";
  std::ostringstream out;
  out << "## Unload-reload cycles\n\nUnload-reload modulus = least-squares slope of the deviator on axial strain over the "
         "cycle's points (reversal, unloading, reloading), both sides at the measured points; noise as for the small-strain "
         "modulus.\n\n| experiment | cycle | reversal strain | amplitude | points compared | measured | simulated | error | z |\n"
         "|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& e : c.experiments)
    for (const auto& cy : e.cycles) {
      out << "| " << e.id << " | " << cy.index + 1 << " | " << fmt(100 * cy.reversal_strain, 3) << " % | "
          << fmt(100 * cy.amplitude, 3) << " % | " << cy.n_points_compared << " / " << cy.n_points_measured << " | ";
      if (cy.compared())
        out << fmt(*cy.modulus.measured / 1e6, 4) << " MPa | " << fmt(cy.modulus.simulated.mean / 1e6, 4) << " MPa | "
            << signed_pct(cy.modulus.rel_error) << " | " << (cy.modulus.z ? fmt(*cy.modulus.z, 3) : std::string("-")) << " |\n";
      else
        out << "- | - | not compared: " << cy.note << " | - |\n";
    }
  if (c.unload_reload_rel_error_rms) out << "\nRMS unload-reload modulus error: " << pct(*c.unload_reload_rel_error_rms) << ".\n";
  return out.str();
}

json comparison_json(const Dataset& dataset, const ModelSpec& model, const ModelEvaluation& ev, const FailureReport& failures,
                     const std::vector<std::uint64_t>& seeds) {
  json j = {{"status", ev.ok ? "ok" : "failed"},
            {"message", ev.message},
            {"dataset", dataset.name},
            {"model", to_json(model)},
            {"model_description", describe_model(model)},
            {"seeds", seeds},
            {"failed_replicates", ev.failed_replicates},
            {"replaced_replicates", replacements_json(ev.replacements)},
            {"core_seconds", ev.core_seconds}};
  j["preparation"] = preparation_json(dataset, ev);
  if (!ev.ok) return j;
  const json c = to_json(ev.comparison);
  j["stress_rmse_rel"] = c["stress_rmse_rel"];
  j["unload_reload_rel_error_rms"] = c["unload_reload_rel_error_rms"];
  j["misfit"] = c["misfit"];
  j["experiments"] = c["experiments"];
  j["where_it_fails"] = to_json(failures);
  return j;
}

std::string describe_model(const ModelSpec& model) {
  std::string s = model.protocol.empty() ? "stock protocol" : "protocol " + model.protocol.dump();
  if (s.size() > 160) s = s.substr(0, 157) + "...";
  for (const auto& e : model.effects) s += " + " + e.effect + (e.parameters.empty() ? "" : " (" + values_text(e.parameters) + ")");
  return s;
}

json overlay_json(const Dataset& dataset, const std::vector<OverlayModel>& models, const FailureReport* failures) {
  json experiments = json::array();
  const auto features = experiment_features(dataset);
  for (std::size_t i = 0; i < dataset.experiments.size(); ++i) {
    const Experiment& e = dataset.experiments[i];
    json measured = {{"axial_strain", e.curve.axial_strain}, {"deviator_Pa", deviator_stress(e.curve, e.confining_pressure_Pa)}};
    if (e.curve.has_volumetric_strain()) measured["volumetric_strain"] = e.curve.volumetric_strain;
    auto cycles_json = [&](const std::vector<UnloadReloadCycle>& cycles) {
      json list = json::array();
      for (const auto& cy : cycles) {
        const CyclePoints p = cycle_points(cy, e.confining_pressure_Pa);
        list.push_back({{"axial_strain", p.axial_strain}, {"deviator_Pa", p.deviator_Pa}});
      }
      return list;
    };
    if (!e.curve.cycles.empty()) measured["cycles"] = cycles_json(e.curve.cycles);
    if (e.initial_density) measured["initial_packing_fraction"] = e.initial_density->packing_fraction();
    json model_list = json::array();
    for (const auto& m : models) {
      if (!m.evaluation || !m.evaluation->ok || i >= m.evaluation->bands.size()) continue;
      const SimulatedBand& b = m.evaluation->bands[i];
      json mj = {{"label", m.label}, {"axial_strain", b.axial_strain}};
      std::vector<double> mean, sd;
      for (std::size_t k = 0; k < b.size(); ++k) {
        mean.push_back(b.stress_mean_Pa[k] - e.confining_pressure_Pa);
        sd.push_back(b.stress_sd_Pa[k]);
      }
      mj["deviator_mean_Pa"] = mean;
      mj["deviator_sd_Pa"] = sd;
      if (b.has_volumetric_strain()) {
        mj["volumetric_mean"] = b.volumetric_mean;
        mj["volumetric_sd"] = b.volumetric_sd;
      }
      json reps = json::array();
      for (const auto& r : b.replicates) reps.push_back(deviator_stress(r, e.confining_pressure_Pa));
      mj["replicates_deviator_Pa"] = reps;
      if (!e.curve.cycles.empty()) {
        json rc = json::array();
        for (const auto& r : b.replicates) rc.push_back(cycles_json(r.cycles));
        mj["replicates_cycles"] = rc;
      }
      const auto& c = m.evaluation->comparison.experiments[i];
      if (c.packing.simulated.n) mj["initial_packing_fraction_mean"] = c.packing.simulated.mean;
      json ur = json::array();
      for (const auto& cy : c.cycles) ur.push_back(opt(cy.modulus.rel_error));
      if (!c.cycles.empty()) mj["unload_reload_rel_error"] = ur;
      mj["stress_rmse_rel"] = c.stress_rmse_rel;
      mj["modulus_rel_error"] = opt(c.modulus.rel_error);
      mj["peak_rel_error"] = opt(c.peak.rel_error);
      mj["chi2"] = c.misfit.chi2;
      mj["n_bins"] = c.misfit.n_bins;
      model_list.push_back(mj);
    }
    experiments.push_back({{"id", e.id},
                           {"confining_pressure_Pa", e.confining_pressure_Pa},
                           {"n_particles", e.n_particles},
                           {"features", features.count(e.id) ? json(features.at(e.id)) : json::object()},
                           {"measured", measured},
                           {"models", model_list}});
  }
  json j = {{"dataset", dataset.name}, {"experiments", experiments}};
  if (failures) j["where_it_fails"] = to_json(*failures);
  return j;
}

std::string comparison_report(const Dataset& dataset, const ModelSpec& model, const ModelEvaluation& ev,
                              const FailureReport& failures) {
  std::ostringstream out;
  out << "# Model versus measurement: " << dataset.name << "\n\n";
  out << "Model: " << describe_model(model) << "\n\n";
  if (!ev.ok) {
    out << "**The model could not be compared:** " << ev.message << "\n";
    return out.str();
  }
  const DatasetComparison& c = ev.comparison;
  out << preparation_section(dataset, ev);
  if (c.preparation.differs) out << "## Errors (read them with the preparation difference above in mind)\n\n";
  int beyond = 0;
  for (const auto& e : c.experiments) beyond += e.misfit.p_value < 0.01;
  out << "**Overall stress error " << pct(c.stress_rmse_rel) << "** of the RMS measured deviator (RMS over "
      << c.experiments.size() << " experiments); misfit chi2 = " << fmt(c.misfit.chi2, 4) << " over " << c.misfit.n_bins
      << " bins (p = " << fmt(c.misfit.p_value, 2) << "); " << beyond << " of " << c.experiments.size()
      << " experiments are beyond the seed and measurement noise (p < 0.01).\n\n";
  out << "Seeds per experiment: " << (c.experiments.empty() ? 0 : c.experiments.front().n_replicates)
      << "; failed replicates: " << ev.failed_replicates << "; engine time " << fmt(ev.core_seconds / 3600.0, 3)
      << " core-hours.\n\n";
  if (!ev.replacements.empty()) {  // replicates whose packing failed, run again with the next derived seed
    out << "Replaced replicates (a packing that failed, run again with the next derived seed):\n\n";
    std::istringstream lines(replacements_text(ev.replacements));
    for (std::string line; std::getline(lines, line);) out << "- " << line << "\n";
    out << "\n";
  }
  out << "| experiment | confining | stress error | bias | modulus error | peak error | volumetric RMSE | chi2 / bins | fit |\n"
         "|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& e : c.experiments) {
    out << "| " << e.id << " | " << kpa(e.confining_pressure_Pa) << " | " << pct(e.stress_rmse_rel) << " | "
        << signed_pct(e.stress_bias_rel) << " | " << signed_pct(e.modulus.rel_error) << " | " << signed_pct(e.peak.rel_error)
        << (e.peak_at_end ? " (still rising)" : "") << " | " << (e.volumetric_rmse ? fmt(*e.volumetric_rmse, 3) : "-") << " | "
        << fmt(e.misfit.chi2, 3) << " / " << e.misfit.n_bins << " | " << fit_phrase(e.misfit) << " |\n";
  }
  out << "\nErrors by strain window (stress error; bias):\n\n| experiment |";
  const auto& windows = c.experiments.empty() ? std::vector<WindowMetrics>{} : c.experiments.front().windows;
  for (const auto& w : windows) out << " " << w.window.name << " [" << fmt(100 * w.window.lower, 2) << "-" << fmt(100 * w.window.upper, 2) << " %] |";
  out << "\n|---|";
  for (std::size_t k = 0; k < windows.size(); ++k) out << "---|";
  out << "\n";
  for (const auto& e : c.experiments) {
    out << "| " << e.id << " |";
    for (const auto& w : e.windows)
      out << " " << (w.stress_rmse_rel ? pct(*w.stress_rmse_rel) + "; " + signed_pct(w.stress_bias_rel) : std::string("-")) << " |";
    out << "\n";
  }
  const std::string cycles = cycles_section(c);
  if (!cycles.empty()) out << "\n" << cycles;
  out << "\n" << failures_section(failures, c);
  out << "\nPlots: overlay.png (measured curve over the simulation's mean +- one seed-to-seed standard deviation, "
         "and each seed), residuals.png (errors against the experiment features).\n";
  return out.str();
}

std::string diagnosis_report(const Dataset& dataset, const ModelSpec& base, const Diagnosis& d) {
  std::ostringstream out;
  out << "# Diagnosis: " << dataset.name << "\n\nBase model: " << describe_model(base) << "\n\n";
  if (!d.ok) {
    out << "**The diagnosis could not run:** " << d.message << "\n";
    return out.str();
  }
  const Selection& s = d.selection;
  out << "## Verdict\n\n**" << s.verdict.statement << "**\n\n(kind: " << s.verdict.kind << ")\n\n";
  if (!s.verdict.recommendations.empty()) {
    out << (s.verdict.resolved ? "Measurements that would make it firmer or test it further:\n\n"
                               : "Which measurement would resolve it:\n\n");
    for (const auto& r : s.verdict.recommendations) out << "- **" << r.measurement << "**: " << r.reason << "\n";
    out << "\n";
  }
  out << "## Ranking\n\n";
  if (d.strategy == DiagnosisStrategy::Staged)
    out << "Staged diagnosis: every candidate was first screened on a cheap design (see \"Screening\" below); those whose "
           "optimistic bound could still decide the verdict were fitted on the full design (at the screening's predicted "
           "best, then at the prediction corrected by that evaluation) and ";
  else
    out << "Each candidate was calibrated alone on top of the base model with the same seeds (common random numbers) and ";
  out << "judged with the base model's noise";
  if (!d.validation_seeds.empty())
    out << ", on " << d.validation_seeds.size() << " held-out seeds (" << d.validation_seeds.front() << ".."
        << d.validation_seeds.back() << ") that the fit never saw: the best of a few noisy evaluations is biased low, the "
           "held-out evaluation is not";
  out << ". "
      << criterion_name(s.criterion) << " = -2 ln L + k ln n (n = " << s.baseline.n_bins
      << " misfit bins); delta > 0 is better than the base (" << fmt(s.baseline_criterion, 5) << "); resolved needs delta >= 10, "
         "a lead of >= 6 over the runner-up, lower stress and small-strain modulus errors and every experiment within noise (Holm-adjusted p >= 0.01)"
      << (s.dispersion > 1.0 ? "; misfit differences are divided by the model discrepancy " + fmt(s.dispersion, 3) +
                                   " (the best model's chi2 per degree of freedom)"
                             : std::string())
      << ".\n\n";
  out << "| rank | effect | fitted parameters | stress error before -> after | modulus error before -> after | -2 ln L before -> after | delta "
      << criterion_name(s.criterion) << " | fixes | leaves | worsens |\n|---|---|---|---|---|---|---|---|---|---|\n";
  int rank = 0;
  for (const auto& r : s.ranking) {
    if (r.status == "screened_out") {
      out << "| " << ++rank << " | " << r.effect << " | screened out (" << values_text(r.parameters) << "): " << r.message
          << " | - | - | - | <= " << (r.optimistic_delta ? fmt(*r.optimistic_delta, 3) : std::string("?")) << " | - | - | - |\n";
      continue;
    }
    out << "| " << ++rank << " | " << r.effect << " | " << (r.ok ? values_text(r.parameters) : "failed: " + r.message) << " | "
        << pct(r.error_before) << " -> " << pct(r.error_after) << " | "
        << (r.modulus_error_before && r.modulus_error_after ? pct(*r.modulus_error_before) + " -> " + pct(*r.modulus_error_after)
                                                            : std::string("-"))
        << " | " << fmt(r.misfit_before, 5) << " -> " << fmt(r.misfit_after, 5) << " | " << fmt(r.delta_criterion, 3) << " | ";
    auto list = [&](const std::vector<std::string>& v) {
      std::string t;
      for (const auto& x : v) t += (t.empty() ? "" : ", ") + x;
      return t.empty() ? std::string("-") : t;
    };
    out << list(r.fixes) << " | " << list(r.leaves) << " | " << list(r.worsens) << " |\n";
  }
  out << "\n";
  if (d.strategy == DiagnosisStrategy::Staged && !d.screening.empty()) {
    out << "## Screening\n\nDesign: " << d.screening_design.dump() << "\n\n"
        << "| candidate | predicted best (user units) | predicted -2 ln L gain | sd | optimistic gain | charge | same-seed "
           "decorrelation | decision |\n|---|---|---|---|---|---|---|---|\n";
    for (const auto& c : d.screening) {
      std::string values;
      for (double v : c.values) values += (values.empty() ? "" : ", ") + fmt(v, 4);
      out << "| " << c.effect << " | " << (c.usable ? values : "-") << " | " << (c.usable ? fmt(c.predicted_gain, 4) : "-")
          << " | " << (c.usable ? fmt(c.gain_sd, 3) : "-") << " | " << (c.usable ? fmt(c.optimistic_gain, 4) : "-") << " | "
          << fmt(c.charge, 3) << " | " << fmt(c.decorrelation, 2) << " | "
          << (c.reason.empty() ? (c.message.empty() ? "-" : c.message) : c.reason) << " |\n";
    }
    out << "\n";
  }
  // Effort per stage and candidate.
  out << "## Cost\n\n| stage | evaluations | engine runs | core-hours |\n|---|---|---|---|\n";
  for (const auto& st : d.stages)
    out << "| " << st.name << " | " << st.evaluations << " | " << st.runs << " | " << fmt(st.core_seconds / 3600.0, 3) << " |\n";
  out << "\nFull-design evaluations per candidate: ";
  for (std::size_t i = 0; i < d.calibrations.size(); ++i) {
    const auto& c = d.calibrations[i];
    std::string names;
    for (const auto& e : c.effects) names += (names.empty() ? "" : "+") + e;
    out << (i ? "; " : "") << (names.empty() ? "?" : names) << " " << c.evaluations;
  }
  out << ". Total engine time " << fmt(d.core_seconds / 3600.0, 3) << " core-hours, " << d.runs << " runs asked for (cache hits included).\n\n";
  if (d.forecast.made) {
    const std::string who = detail::join(d.forecast.refined);
    out << "Forecast when the screening ended (" << fmt(d.forecast.core_seconds_done / 3600.0, 3) << " core-hours spent): "
        << d.forecast.runs << " runs, " << fmt(d.forecast.core_seconds / 3600.0, 3) << " core-hours in all, refining "
        << (who.empty() ? "none" : who) << (d.forecast.pairs ? ", then one pair" : "") << ".\n\n";
  }
  out << failures_section(d.failures, d.baseline.comparison);
  return out.str();
}

std::string history_csv(const CalibrationResult& r) {
  std::ostringstream out;
  out << "evaluation,batch";
  for (const auto& n : r.parameter_names) out << "," << n;
  out << ",status,stress_rmse_rel,misfit,best_stress_rmse_rel,best_misfit,core_seconds\n";
  out.precision(10);
  for (const auto& s : r.history) {
    out << s.evaluation << "," << s.batch;
    for (double v : s.values) out << "," << v;
    out << "," << (s.ok ? "ok" : "failed") << "," << (s.ok ? fmt(s.stress_rmse_rel, 8) : "") << ","
        << (s.ok ? fmt(s.misfit, 10) : "") << "," << (std::isfinite(s.best_stress_rmse_rel) ? fmt(s.best_stress_rmse_rel, 8) : "")
        << "," << (std::isfinite(s.best_misfit) ? fmt(s.best_misfit, 10) : "") << "," << s.core_seconds << "\n";
  }
  return out.str();
}

std::string calibration_report(const Dataset& dataset, const CalibrationResult& r) {
  std::ostringstream out;
  std::string names;
  for (const auto& e : r.effects) names += (names.empty() ? "" : " + ") + e;
  out << "# Calibration of " << names << " on " << dataset.name << "\n\n";
  if (!r.ok) {
    out << "**The calibration failed:** " << r.message << "\n";
    return out.str();
  }
  out << "Before (base model): stress error " << pct(r.before.comparison.stress_rmse_rel) << ", -2 ln L "
      << fmt(r.before.comparison.misfit.neg2_log_likelihood, 6) << ".\n\nAfter: stress error "
      << pct(r.after.comparison.stress_rmse_rel) << ", -2 ln L " << fmt(r.after.comparison.misfit.neg2_log_likelihood, 6)
      << " with ";
  for (std::size_t i = 0; i < r.parameter_names.size(); ++i)
    out << (i ? ", " : "") << r.parameter_names[i] << " = " << fmt(r.best_values[i], 4);
  if (r.parameter_names.empty()) out << "the switch on";
  out << " (" << r.evaluations << " evaluations, " << fmt(r.core_seconds / 3600.0, 3) << " core-hours).\n\n";
  out << "## The error, iteration by iteration\n\n| evaluation | batch |";
  for (const auto& n : r.parameter_names) out << " " << n << " |";
  out << " stress error | -2 ln L | best stress error so far | best -2 ln L so far |\n|---|---|";
  for (std::size_t i = 0; i < r.parameter_names.size(); ++i) out << "---|";
  out << "---|---|---|---|\n";
  for (const auto& s : r.history) {
    out << "| " << s.evaluation << " | " << s.batch << " |";
    for (double v : s.values) out << " " << fmt(v, 4) << " |";
    out << " " << (s.ok ? pct(s.stress_rmse_rel) : "failed") << " | " << (s.ok ? fmt(s.misfit, 6) : "-") << " | "
        << pct(s.best_stress_rmse_rel) << " | " << fmt(s.best_misfit, 6) << " |\n";
  }
  out << "\n## Per experiment\n\n| experiment | stress error before | after | modulus error before | after | peak error before | after |\n"
         "|---|---|---|---|---|---|---|\n";
  const auto& b = r.before.comparison.experiments;
  const auto& a = r.after.comparison.experiments;
  for (std::size_t i = 0; i < b.size() && i < a.size(); ++i)
    out << "| " << b[i].id << " | " << pct(b[i].stress_rmse_rel) << " | " << pct(a[i].stress_rmse_rel) << " | "
        << signed_pct(b[i].modulus.rel_error) << " | " << signed_pct(a[i].modulus.rel_error) << " | "
        << signed_pct(b[i].peak.rel_error) << " | " << signed_pct(a[i].peak.rel_error) << " |\n";
  out << "\nUpdated model (model.json, for `granevo compare --model`): " << describe_model(r.model) << "\n";
  return out.str();
}

}  // namespace granevo::calibration
