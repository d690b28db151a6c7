#include "granevo/calibration/liggghts_simulator.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>

#include "granevo/calibration/effect_fragment.hpp"
#include "granevo/dem/analysis.hpp"
#include "granevo/dem/triaxial.hpp"
#include "granevo/error.hpp"
#include "granevo/io/data_paths.hpp"
#include "granevo/runs/triaxial_job.hpp"
#include "granevo/seeds.hpp"

namespace granevo::calibration {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string hex(std::uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

Variables derived_variables(const dem::TriaxialProtocol& p, const dem::Particle& particle) {
  const double spheres = static_cast<double>(particle.spheres());
  const double f0 = p.packing.initial_radius_fraction;
  // The per-atom mass LIGGGHTS uses for a contact's effective mass (mass-proportional damping,
  // e.g. hertz/stiffness). A sphere is inserted at f0 R with the material density and fix
  // adapt scales its mass with the diameter cubed, ending at the sphere's mass. A clump's atoms
  // carry the whole clump's mass at insertion, which fix adapt scales the same way, ending at
  // M / f0^3 (measured with compute property/atom mass after packing: 6.87e-4 kg for a 2.5 mm
  // triangle trimer, M = 2.36e-4 kg, f0 = 0.7).
  const double contact_mass = particle.is_sphere() ? p.sphere_mass_kg() : spheres * p.sphere_mass_kg() / (f0 * f0 * f0);
  return {{"derived.normal_stiffness_N_per_m", p.normal_stiffness_N_per_m()},
          {"derived.tangential_stiffness_N_per_m", p.tangential_stiffness_N_per_m()},
          {"derived.damping_Ns_per_m", p.damping_Ns_per_m()},
          {"derived.sphere_mass_kg", p.sphere_mass_kg()},
          {"derived.particle_mass_kg", spheres * p.sphere_mass_kg()},
          {"derived.contact_mass_kg", contact_mass},
          {"derived.spheres_per_particle", spheres},
          {"derived.timestep_s", p.timestep()}};
}

}  // namespace

fs::path builtin_effects_folder() { return io::data_path("liggghts_templates/effects"); }

EffectLibrary load_effect_library(const std::vector<fs::path>& user_folders) {
  std::vector<fs::path> folders{builtin_effects_folder()};
  folders.insert(folders.end(), user_folders.begin(), user_folders.end());
  return EffectLibrary::load(folders);
}

Curve loading_curve(const std::vector<double>& strain, const std::vector<double>& stress, const std::vector<double>& volumetric,
                    const std::vector<int>& phase) {
  Curve c;
  const bool vol = volumetric.size() == strain.size();
  for (std::size_t i = 0; i < strain.size() && i < stress.size(); ++i) {
    if (i < phase.size() && phase[i] != static_cast<int>(dem::LoadPhase::Loading)) continue;
    if (!std::isfinite(strain[i]) || !std::isfinite(stress[i]) || (vol && !std::isfinite(volumetric[i]))) continue;
    if (!c.axial_strain.empty() && !(strain[i] > c.axial_strain.back())) continue;
    c.axial_strain.push_back(strain[i]);
    c.axial_stress_Pa.push_back(stress[i]);
    if (vol) c.volumetric_strain.push_back(volumetric[i]);
  }
  return c;
}

void LiggghtsSimulatorOptions::validate() const {
  if (work_dir.empty()) throw InputError("simulator.work_dir", "must name a folder for the run folders", "''");
  if (jobs < 1 || jobs > 256) throw InputError("simulator.jobs", "must be in [1, 256]", std::to_string(jobs));
  if (!(timeout_s >= 0.0) || !std::isfinite(timeout_s))
    throw InputError("simulator.timeout_s", "must be >= 0 (0 = none)", to_message(timeout_s));
  if (!(strain_margin >= 0.0 && strain_margin <= 1.0))
    throw InputError("simulator.strain_margin", "must be in [0, 1]", to_message(strain_margin));
  if (max_replacements < 0 || max_replacements > 10)
    throw InputError("simulator.max_replacements", "must be in [0, 10]", std::to_string(max_replacements));
}

LiggghtsSimulator::LiggghtsSimulator(EffectLibrary library, LiggghtsSimulatorOptions options)
    : library_(std::move(library)), options_(std::move(options)),
      prep_cache_(options_.preparation_cache.empty() && !options_.work_dir.empty() ? options_.work_dir / "preparation.json"
                                                                                   : options_.preparation_cache) {
  options_.validate();
  service_ = options_.service;
  if (!service_) {
    own_scheduler_ = std::make_unique<runs::ThreadScheduler>(options_.jobs);
    runs::RunServiceOptions so;
    so.reuse = options_.cache;
    service_ = std::make_shared<runs::RunService>(*own_scheduler_, so);
  }
  executor_ = options_.executor ? options_.executor : std::make_shared<runs::TriaxialExecutor>();
  cost_model_ = options_.cost_model ? options_.cost_model : std::make_shared<runs::CostModel>();
  // What the runs of an earlier session (a resume) taught: their steps and core times.
  service_->for_each_recorded([this](const runs::Job& job, const runs::JobResult& result) {
    if (job.spec.value("kind", "") != "triaxial" || !result.value.is_object()) return;
    try {
      const runs::TriaxialRun run = runs::TriaxialRun::from_json(job.spec);
      nlohmann::json summary = result.value;
      summary.erase("curve");
      cost_model_->observe(run.particle, run.protocol, dem::TriaxialResult::from_json(summary));
    } catch (const std::exception&) {  // a record of another kind of job: nothing to learn
    }
  });
}

runs::CostPrediction LiggghtsSimulator::predict_cost(const Dataset& dataset, const std::vector<SimulationRequest>& requests) const {
  std::vector<std::pair<dem::Particle, dem::TriaxialProtocol>> runs;
  for (const auto& r : requests)
    for (const auto& e : dataset.experiments) {
      const dem::TriaxialProtocol p = protocol_for(e, r.model);
      for (std::size_t k = 0; k < r.seeds.size(); ++k) runs.emplace_back(particle_for(e), p);
    }
  return cost_model_->predict(runs, service_->concurrency());
}

dem::Particle LiggghtsSimulator::particle_for(const Experiment& e) { return dem::Particle(e.shape); }

json LiggghtsSimulator::unmatched_protocol(const Experiment& e, const ModelSpec& model) const {
  json j = model.protocol.is_object() ? model.protocol : json::object();
  j["particles"]["count"] = e.n_particles;
  j["particles"]["sphere_radius_m"] = e.shape.sphere_radius;
  j["loading"]["confining_pressure_Pa"] = e.confining_pressure_Pa;
  j["loading"]["strain_rate_per_s"] = e.strain_rate_per_s;
  if (e.curve.axial_strain.empty()) throw InputError("experiment " + e.id, "has no measured points", "an empty curve");
  const double last = e.curve.axial_strain.back();
  {
    // The sampling interval and the modulus window come from the model's protocol.
    const dem::TriaxialProtocol stock;
    auto number_at = [&](const std::string& key, double fallback) {
      const json* v = find_dotted(j, key);
      return v && v->is_number() ? v->get<double>() : fallback;
    };
    const double sample = number_at("loading.sample_strain", stock.loading.sample_strain);
    const double window = number_at("analysis.window_strain", stock.analysis.window_strain);
    double final_strain = std::max(last * (1.0 + options_.strain_margin), last + 2.0 * sample);
    final_strain = std::max({final_strain, window, 10.0 * sample});
    j["loading"]["final_strain"] = std::min(final_strain, 0.3);
  }
  // Every measured unload-reload cycle, at its reversal strain and amplitude
  // (loading.unload_reload.cycles: the engine runs them all in one test).
  if (!e.curve.cycles.empty()) {
    json cycles = json::array();
    for (const UnloadReloadCycle& c : e.curve.cycles)
      cycles.push_back({{"at_strain", c.reversal_strain}, {"amplitude", c.amplitude()}});
    j["loading"]["unload_reload"] = {{"cycles", cycles}};
  }
  const dem::Particle particle = particle_for(e);
  json full = dem::TriaxialProtocol::from_json(j, "model.protocol").to_json();
  const EffectLibrary bound = bind_protocol_defaults(library_, full);
  const ModelSpec completed = complete_model(model, bound);
  for (const auto& setting : completed.effects) {
    const EffectDescription& effect = bound.get(setting.effect);
    if (effect_is_off(effect, setting)) continue;
    const EffectFragment fragment = load_fragment(effect);
    Variables vars = derived_variables(dem::TriaxialProtocol::from_json(full), particle);
    for (const auto& [name, value] : setting.parameters) vars[name] = value;
    full = apply_fragment(fragment, full, vars, "effect " + effect.name);
    full = dem::TriaxialProtocol::from_json(full, "effect " + effect.name + " (" + fragment.display + ") protocol").to_json();
  }
  return full;
}

dem::TriaxialProtocol LiggghtsSimulator::protocol_for(const Experiment& e, const ModelSpec& model) const {
  json full = unmatched_protocol(e, model);
  const PreparationSpec spec = preparation_spec(model.preparation);
  if (const auto target = spec.target_for(e)) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (auto it = matched_.find(match_key(e, model, *target)); it != matched_.end() && it->second.search.usable())
      full["packing"]["friction"] = it->second.packing_friction;
  }
  return dem::TriaxialProtocol::from_json(full);
}

std::string LiggghtsSimulator::check(const Experiment& experiment, const ModelSpec& model) {
  try {
    dem::check_triaxial_input(particle_for(experiment), protocol_for(experiment, model));
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

std::vector<ReplicateReplacement> LiggghtsSimulator::replacements() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return replacements_;
}

LiggghtsSimulator::Counters LiggghtsSimulator::counters() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return counters_;
}

Simulation LiggghtsSimulator::simulate(const Experiment& experiment, const ModelSpec& model,
                                       const std::vector<std::uint64_t>& seeds) {
  return simulate_prepared({&experiment}, {{model, seeds}}).front().front();
}

std::vector<Simulation> LiggghtsSimulator::simulate_all(const Dataset& dataset, const ModelSpec& model,
                                                        const std::vector<std::uint64_t>& seeds) {
  std::vector<const Experiment*> experiments;
  for (const auto& e : dataset.experiments) experiments.push_back(&e);
  return simulate_prepared(experiments, {{model, seeds}}).front();
}

std::vector<std::vector<Simulation>> LiggghtsSimulator::simulate_batch(const Dataset& dataset,
                                                                       const std::vector<SimulationRequest>& requests) {
  std::vector<const Experiment*> experiments;
  for (const auto& e : dataset.experiments) experiments.push_back(&e);
  return simulate_prepared(experiments, requests);
}

std::vector<std::vector<Simulation>> LiggghtsSimulator::run_batch(const std::vector<const Experiment*>& experiments,
                                                                  const std::vector<SimulationRequest>& requests) {
  // Protocols first: a model the simulator cannot accept throws here, before any run.
  struct Prepared {
    dem::Particle particle;
    dem::TriaxialProtocol protocol;
    fs::path dir;
    double predicted_core_seconds = 0.0;
  };
  std::vector<std::vector<Prepared>> prepared(requests.size());  // [request][experiment]
  for (std::size_t m = 0; m < requests.size(); ++m)
    for (const Experiment* e : experiments) {
      Prepared p{particle_for(*e), protocol_for(*e, requests[m].model), {}, 0.0};
      const std::string key = p.protocol.to_json().dump() + "|" + runs::particle_key(p.particle);
      std::string safe_id = e->id;
      for (auto& c : safe_id)
        if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.')) c = '_';
      p.dir = options_.work_dir / safe_id / hex(seeds::fnv1a(key));
      p.predicted_core_seconds = cost_model_->predict(p.particle, p.protocol).core_seconds;
      prepared[m].push_back(std::move(p));
    }

  // One slot per (model, experiment, replicate); a replaced replicate moves to its next seed.
  struct Slot {
    std::size_t request = 0, experiment = 0, replicate = 0;
    std::uint64_t engine_seed = 0;   // of the current attempt
    std::uint64_t first_engine_seed = 0;
    int attempt = 0;                 // 0: the replicate's own seed
    bool ok = false;
    Curve curve;
    std::string message;
    double core_seconds = 0.0;
  };
  std::vector<Slot> slots;
  for (std::size_t m = 0; m < requests.size(); ++m)
    for (std::size_t i = 0; i < experiments.size(); ++i)
      for (std::size_t k = 0; k < requests[m].seeds.size(); ++k) {
        Slot slot;
        slot.request = m;
        slot.experiment = i;
        slot.replicate = k;
        slot.engine_seed = slot.first_engine_seed = seeds::for_experiment(experiments[i]->id, requests[m].seeds[k]);
        slots.push_back(std::move(slot));
      }
  std::vector<std::vector<ReplicateReplacement>> replacements(slots.size());

  std::vector<std::size_t> round(slots.size());
  for (std::size_t j = 0; j < slots.size(); ++j) round[j] = j;
  while (!round.empty()) {
    std::vector<runs::Job> jobs;
    jobs.reserve(round.size());
    for (std::size_t j : round) {
      const Slot& slot = slots[j];
      const Prepared& p = prepared[slot.request][slot.experiment];
      const runs::TriaxialRun run{p.particle, p.protocol, slot.engine_seed, p.dir / ("seed_" + std::to_string(slot.engine_seed)),
                                  options_.timeout_s, options_.worker, options_.keep_runs};
      std::string label = experiments[slot.experiment]->id + " seed " + std::to_string(requests[slot.request].seeds[slot.replicate]);
      if (slot.attempt > 0) label += " (replacement " + std::to_string(slot.attempt) + ")";
      jobs.push_back(run.job(std::move(label), p.predicted_core_seconds));
    }
    int done = 0;
    std::vector<bool> learn(jobs.size(), false);  // a run not seen before: the cost model learns from it
    const auto results = service_->run(jobs, *executor_, [&](const runs::RunEvent& ev) {
      const Slot& slot = slots[round[ev.index]];
      learn[ev.index] = ev.source == runs::RunProgress::Source::Executed;  // resumed ones were learnt at opening
      const bool cached = ev.source != runs::RunProgress::Source::Executed;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (ev.source == runs::RunProgress::Source::Repeated) {
          ++counters_.cache_hits;
        } else {
          ++counters_.runs;
          counters_.core_seconds += ev.result.core_seconds;
          if (!ev.result.ok) ++counters_.failures;
          if (ev.source == runs::RunProgress::Source::Resumed) ++counters_.resumed;
          if (slot.attempt > 0) ++counters_.replacements;
        }
      }
      ++done;
      if (options_.on_run) {
        std::string message = ev.result.message;
        if (!message.empty()) message += " (run folder " + ev.job.spec.value("run_dir", std::string()) + ")";
        options_.on_run(RunReport{experiments[slot.experiment]->id, requests[slot.request].seeds[slot.replicate],
                                  ev.result.ok, cached, message, ev.result.core_seconds, ev.result.wall_seconds, done,
                                  static_cast<int>(jobs.size()), ev.source == runs::RunProgress::Source::Resumed,
                                  slot.attempt});
      }
    });
    std::vector<std::size_t> next;
    for (std::size_t k = 0; k < round.size(); ++k) {
      Slot& slot = slots[round[k]];
      const runs::JobResult& r = results[k];
      slot.core_seconds += std::isfinite(r.core_seconds) ? r.core_seconds : 0.0;
      slot.ok = false;
      slot.message.clear();
      const dem::TriaxialResult t = runs::triaxial_result(r);
      if (learn[k]) {
        const Prepared& p = prepared[slot.request][slot.experiment];
        cost_model_->observe(p.particle, p.protocol, t);
      }
      if (r.ok) {
        slot.curve = simulated_curve(t.curve, t.packing_fraction);
        slot.ok = slot.curve.size() >= 2;
        if (!slot.ok) slot.message = "the run returned fewer than 2 loading samples";
      } else {
        slot.message = r.message.empty() ? "the triaxial test failed" : r.message;
      }
      if (!slot.ok) slot.message += " (run folder " + jobs[k].spec.value("run_dir", std::string()) + ")";
      if (slot.attempt > 0) {
        replacements[round[k]].back().ok = slot.ok;
        std::lock_guard<std::mutex> lock(mutex_);
        for (auto& x : replacements_)
          if (x.experiment == experiments[slot.experiment]->id && x.engine_seed == slot.engine_seed) x.ok = slot.ok;
      }
      // A bad packing of this seed: the replicate gets the next derived seed.
      if (!slot.ok && runs::classify_failure(r.message) == runs::FailureKind::Packing &&
          slot.attempt < options_.max_replacements) {
        ReplicateReplacement rep;
        rep.experiment = experiments[slot.experiment]->id;
        rep.seed = requests[slot.request].seeds[slot.replicate];
        rep.attempt = slot.attempt + 1;
        rep.failed_engine_seed = slot.engine_seed;
        rep.reason = r.message;
        rep.engine_seed = seeds::replacement(slot.first_engine_seed, rep.attempt);
        replacements[round[k]].push_back(rep);
        {
          std::lock_guard<std::mutex> lock(mutex_);
          const bool known = std::any_of(replacements_.begin(), replacements_.end(), [&](const ReplicateReplacement& x) {
            return x.experiment == rep.experiment && x.failed_engine_seed == rep.failed_engine_seed;
          });
          if (!known) replacements_.push_back(rep);
        }
        slot.attempt = rep.attempt;
        slot.engine_seed = rep.engine_seed;
        next.push_back(round[k]);
      }
    }
    round = std::move(next);
  }
  // Tidy: drop the model folders that only held removed successful runs.
  if (!options_.keep_runs)
    for (const auto& per_model : prepared)
      for (const auto& p : per_model) {
        std::error_code ec;
        if (fs::is_directory(p.dir, ec) && fs::is_empty(p.dir, ec)) fs::remove(p.dir, ec);
      }

  std::vector<std::vector<Simulation>> sims(requests.size(), std::vector<Simulation>(experiments.size()));
  for (std::size_t j = 0; j < slots.size(); ++j) {
    Slot& slot = slots[j];
    Simulation& s = sims[slot.request][slot.experiment];
    const std::uint64_t seed = requests[slot.request].seeds[slot.replicate];
    s.core_seconds += slot.core_seconds;
    s.replacements.insert(s.replacements.end(), replacements[j].begin(), replacements[j].end());
    if (slot.ok) {
      s.replicates.push_back(std::move(slot.curve));
      s.seeds.push_back(seed);
    } else {
      std::string why = slot.message;
      if (slot.attempt > 0) why += " (after " + std::to_string(slot.attempt) + " replacement seed" + (slot.attempt > 1 ? "s" : "") + ")";
      s.failures.push_back({seed, why});
    }
  }
  return sims;
}

}  // namespace granevo::calibration

// =============================================================================================
// Sample preparation: simulated curves with their cycles and packing fraction, and matching
// the initial packing fraction by the packing-stage friction (docs/calibration.md, "Sample
// preparation"). The search itself is calibration/preparation.cpp; here are its engine probes.

namespace granevo::calibration {

Curve simulated_curve(const dem::StressStrainCurve& c, double initial_packing_fraction) {
  Curve out;
  if (std::isfinite(initial_packing_fraction) && initial_packing_fraction > 0.0 && initial_packing_fraction < 1.0)
    out.initial_packing_fraction = initial_packing_fraction;
  const std::size_t n = std::min(c.axial_strain.size(), c.axial_stress_Pa.size());
  const bool vol = c.volumetric_strain.size() == c.axial_strain.size();
  const int unloading = static_cast<int>(dem::LoadPhase::Unloading);
  double max_strain = -std::numeric_limits<double>::infinity();
  bool open = false;  // the last cycle still takes reloading points
  int previous = static_cast<int>(dem::LoadPhase::Loading);
  auto push = [&](CurveBranch& b, std::size_t i) {
    b.axial_strain.push_back(c.axial_strain[i]);
    b.axial_stress_Pa.push_back(c.axial_stress_Pa[i]);
    if (vol) b.volumetric_strain.push_back(c.volumetric_strain[i]);
  };
  for (std::size_t i = 0; i < n; ++i) {
    const double e = c.axial_strain[i], s = c.axial_stress_Pa[i];
    if (!std::isfinite(e) || !std::isfinite(s) || (vol && !std::isfinite(c.volumetric_strain[i]))) continue;
    const int phase = i < c.phase.size() ? c.phase[i] : static_cast<int>(dem::LoadPhase::Loading);
    if (phase == unloading) {
      if (previous != unloading || !open) {
        if (out.axial_strain.empty()) continue;  // nothing to reverse from
        UnloadReloadCycle cycle;
        cycle.reversal_strain = out.axial_strain.back();
        cycle.reversal_stress_Pa = out.axial_stress_Pa.back();
        out.cycles.push_back(std::move(cycle));
        open = true;
      }
      previous = phase;
      CurveBranch& b = out.cycles.back().unloading;
      if (e < (b.empty() ? out.cycles.back().reversal_strain : b.axial_strain.back())) push(b, i);
      continue;
    }
    previous = phase;
    if (e > max_strain) {
      out.axial_strain.push_back(e);
      out.axial_stress_Pa.push_back(s);
      if (vol) out.volumetric_strain.push_back(c.volumetric_strain[i]);
      max_strain = e;
      open = false;
    } else if (open) {
      UnloadReloadCycle& cy = out.cycles.back();
      CurveBranch& b = cy.reloading;
      if (e > (b.empty() ? cy.lowest_strain() : b.axial_strain.back()) && e <= cy.reversal_strain) push(b, i);
    }
  }
  // A cycle whose unloading got no point (a reversal at the end of the test) is no cycle.
  std::erase_if(out.cycles, [](const UnloadReloadCycle& cy) { return cy.unloading.empty(); });
  return out;
}

namespace {

// The probe protocol: the run's protocol at one packing friction, compressed only a few
// samples (the packing fraction is measured at the end of consolidation, before shear).
// With loading.stop_after = "packing" the engine skips the compression altogether (and gives
// bit for bit the packing of the full test with the same seed).
constexpr bool kEngineStopsAfterPacking = true;

json probe_protocol(json full, double friction) {
  full["packing"]["friction"] = friction;
  const dem::TriaxialProtocol p = dem::TriaxialProtocol::from_json(full);
  full["loading"]["unload_reload"]["enabled"] = false;
  const double final_strain = std::max(1.2 * p.loading.ramp_strain, 10.0 * p.loading.sample_strain);
  full["loading"]["final_strain"] = final_strain;
  // The modulus windows must fit in the compression (analysis is not part of the packing).
  full["analysis"]["small_strain_window"] = std::min(p.analysis.small_strain_window, final_strain);
  full["analysis"]["window_strain"] = std::min(p.analysis.window_strain, final_strain);
  if (p.analysis.estimator == dem::ModulusEstimator::UnloadReload) full["analysis"]["estimator"] = "small-strain-slope";
  if constexpr (kEngineStopsAfterPacking) full["loading"]["stop_after"] = "packing";
  return full;
}

std::string packing_key(const json& full, const dem::Particle& particle, const std::vector<std::uint64_t>& engine_seeds) {
  std::string seeds;
  for (auto s : engine_seeds) seeds += std::to_string(s) + ",";
  return hex(seeds::fnv1a(packing_protocol(full).dump() + "|" + runs::particle_key(particle) + "|seeds " + seeds));
}

std::vector<std::uint64_t> probe_engine_seeds(const Experiment& e, const PreparationOptions& o) {
  std::vector<std::uint64_t> seeds;
  for (auto s : o.probe_seeds) seeds.push_back(seeds::for_experiment(e.id, s));
  return seeds;
}

// The grains' friction of a complete protocol (the upper bound of the search by default).
double grain_friction(const json& full) { return full.at("contact").at("friction").get<double>(); }

std::string safe_name(std::string id) {
  for (auto& c : id)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.')) c = '_';
  return id;
}

}  // namespace

std::string LiggghtsSimulator::match_key(const Experiment& e, const ModelSpec& model, double target) const {
  const PreparationSpec spec = preparation_spec(model.preparation);
  const json full = unmatched_protocol(e, model);
  char buf[160];
  std::snprintf(buf, sizeof buf, "|target %.17g|tol %.17g|bounds %.17g %.17g", target, spec.options.tolerance,
                spec.min_friction.value_or(0.0), spec.max_friction.value_or(grain_friction(full)));
  return packing_key(full, particle_for(e), probe_engine_seeds(e, spec.options)) + buf;
}

std::vector<PackingProbe> LiggghtsSimulator::run_probes(const std::vector<std::pair<const Experiment*, json>>& requests,
                                                        const std::vector<std::uint64_t>& probe_seeds) {
  // Packing-only runs, all through the run service: on its threads or MPI ranks, recorded in
  // its ledger (a resumed command does not probe again).
  std::vector<PackingProbe> probes(requests.size());
  std::vector<runs::Job> jobs;
  std::vector<std::pair<std::size_t, std::size_t>> where;  // job -> (request, seed index)
  for (std::size_t r = 0; r < requests.size(); ++r) {
    probes[r].friction = requests[r].second.at("packing").at("friction").get<double>();
    probes[r].packing_fractions.assign(probe_seeds.size(), std::numeric_limits<double>::quiet_NaN());
    const Experiment& e = *requests[r].first;
    const dem::TriaxialProtocol protocol = dem::TriaxialProtocol::from_json(probe_protocol(requests[r].second, probes[r].friction));
    const dem::Particle particle = particle_for(e);
    const double predicted = cost_model_->predict(particle, protocol).core_seconds;
    for (std::size_t k = 0; k < probe_seeds.size(); ++k) {
      const std::uint64_t seed = seeds::for_experiment(e.id, probe_seeds[k]);
      char name[64];
      std::snprintf(name, sizeof name, "probe_mu%.6g_seed_%llu", probes[r].friction, static_cast<unsigned long long>(seed));
      const runs::TriaxialRun run{particle, protocol, seed, options_.work_dir / "preparation" / safe_name(e.id) / name,
                                  options_.timeout_s, options_.worker, options_.keep_runs};
      char label[128];
      std::snprintf(label, sizeof label, "%s packing probe (friction %.4g) seed %llu", e.id.c_str(), probes[r].friction,
                    static_cast<unsigned long long>(probe_seeds[k]));
      jobs.push_back(run.job(label, predicted));
      where.emplace_back(r, k);
    }
  }
  const auto results = service_->run(jobs, *executor_, [&](const runs::RunEvent& ev) {
    const auto [r, k] = where[ev.index];
    const bool executed = ev.source == runs::RunProgress::Source::Executed;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (ev.source == runs::RunProgress::Source::Repeated) {
        ++counters_.cache_hits;
      } else {
        ++counters_.probe_runs;
        counters_.probe_core_seconds += ev.result.core_seconds;
        counters_.core_seconds += ev.result.core_seconds;
        if (ev.source == runs::RunProgress::Source::Resumed) ++counters_.resumed;
      }
    }
    if (options_.on_run) {
      std::string message = ev.result.ok ? "" : ev.result.message + " (run folder " + ev.job.spec.value("run_dir", std::string()) + ")";
      char what[96];
      std::snprintf(what, sizeof what, " (packing probe, friction %.4g)", probes[r].friction);
      options_.on_run(RunReport{requests[r].first->id + what, probe_seeds[k], ev.result.ok, !executed, message,
                                ev.result.core_seconds, ev.result.wall_seconds, ev.done, ev.total,
                                ev.source == runs::RunProgress::Source::Resumed, 0});
    }
  });
  for (std::size_t j = 0; j < jobs.size(); ++j) {
    const auto [r, k] = where[j];
    const dem::TriaxialResult t = runs::triaxial_result(results[j]);
    if (results[j].ok && std::isfinite(t.packing_fraction)) probes[r].packing_fractions[k] = t.packing_fraction;
    probes[r].core_seconds += std::isfinite(results[j].core_seconds) ? results[j].core_seconds : 0.0;
  }
  return probes;
}

std::vector<PreparationOutcome> LiggghtsSimulator::prepare(const std::vector<const Experiment*>& experiments,
                                                           const ModelSpec& model) {
  const PreparationSpec spec = preparation_spec(model.preparation);
  std::vector<PreparationOutcome> outcomes(experiments.size());
  struct Active {
    std::size_t index;
    std::string match, packing;
    json full;
    PackingFrictionSearch search;
  };
  std::vector<Active> active;
  const ModelSpec base{model.protocol, {}, model.preparation};
  for (std::size_t i = 0; i < experiments.size(); ++i) {
    const Experiment& e = *experiments[i];
    const json full = unmatched_protocol(e, model);
    PreparationOutcome& o = outcomes[i];
    const json& pf = full.at("packing").at("friction");
    o.packing_friction = pf.is_number() ? pf.get<double>() : grain_friction(full);
    const auto target = spec.target_for(e);
    if (!target) continue;
    if (full.at("contact").contains("properties") && full["contact"]["properties"].contains("coefficientFriction"))
      throw InputError("model.preparation", "cannot set the packing friction when contact.properties sets coefficientFriction "
                                            "directly (experiment " + e.id + ")", "coefficientFriction");
    o.method = "matched";
    o.target = target;
    const std::string key = match_key(e, model, *target);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (auto it = matched_.find(key); it != matched_.end()) {
        o = it->second;
        o.reused = true;
        continue;
      }
    }
    const double lo = spec.min_friction.value_or(0.0), hi = spec.max_friction.value_or(grain_friction(full));
    if (!(hi > lo)) {
      o.search.status = "failed";
      o.search.target = *target;
      o.search.message = "no packing friction to search: the upper bound " + to_message(hi) + " (the grains' friction) is not above " +
                         to_message(lo) + " (set model.preparation.max_packing_friction)";
      continue;
    }
    const std::string pkey = packing_key(full, particle_for(e), probe_engine_seeds(e, spec.options));
    const std::optional<PackingCurve> known = prep_cache_.find(pkey);
    if (auto done = prep_cache_.find_result(key)) {  // searched before, in this output folder
      o.search = *done;
      if (known) o.search.curve = *known;
      if (o.search.usable()) o.packing_friction = o.search.friction;
      o.reused = true;
      std::lock_guard<std::mutex> lock(mutex_);
      matched_[key] = o;
      continue;
    }
    double start = std::clamp(o.packing_friction, lo, hi);
    std::optional<double> hint;
    std::optional<int> budget;
    if (!model.effects.empty()) {
      // A candidate: start from the base model's matched friction, its curve's slope there.
      std::lock_guard<std::mutex> lock(mutex_);
      if (auto it = matched_.find(match_key(e, base, *target)); it != matched_.end() && it->second.search.usable()) {
        start = std::clamp(it->second.packing_friction, lo, hi);
        hint = it->second.search.curve.slope_near(start);
        budget = spec.options.max_derived_probes;
        o.from_base_model = true;
      }
    }
    active.push_back({i, key, pkey, full,
                      PackingFrictionSearch(*target, start, lo, hi, spec.options, known ? &*known : nullptr, hint, budget)});
  }
  // All searches step together: one pool of probes per round.
  while (true) {
    std::vector<std::pair<const Experiment*, json>> requests;
    std::vector<Active*> asking;
    for (auto& a : active)
      if (auto f = a.search.next()) {
        json p = a.full;
        p["packing"]["friction"] = *f;
        requests.emplace_back(experiments[a.index], std::move(p));
        asking.push_back(&a);
      }
    if (requests.empty()) break;
    // Probe seeds are per experiment user seeds; engine seeds are derived inside.
    const std::vector<PackingProbe> probes = run_probes(requests, spec.options.probe_seeds);
    for (std::size_t r = 0; r < asking.size(); ++r) asking[r]->search.tell(probes[r]);
  }
  for (auto& a : active) {
    PreparationOutcome& o = outcomes[a.index];
    o.search = a.search.result();
    if (o.search.usable()) o.packing_friction = o.search.friction;
    const Experiment& e = *experiments[a.index];
    prep_cache_.store(a.packing, o.search.curve,
                      {{"experiment", e.id},
                       {"shape", shape_words(e.shape)},
                       {"confining_pressure_Pa", e.confining_pressure_Pa},
                       {"n_particles", e.n_particles},
                       {"probe_seeds", spec.options.probe_seeds},
                       {"effects", to_json(model)["effects"]}});
    prep_cache_.store_result(a.match, o.search);
    std::lock_guard<std::mutex> lock(mutex_);
    matched_[a.match] = o;
  }
  return outcomes;
}

std::vector<std::vector<Simulation>> LiggghtsSimulator::simulate_prepared(const std::vector<const Experiment*>& experiments,
                                                                          const std::vector<SimulationRequest>& requests) {
  // Each model's preparation first (a no-op for models that match nothing), then every run of
  // every model in one batch where all experiments can be run; otherwise model by model.
  std::vector<std::vector<PreparationOutcome>> outcomes;
  bool all_usable = true;
  for (const auto& r : requests) {
    outcomes.push_back(prepare(experiments, r.model));
    for (const auto& o : outcomes.back()) all_usable = all_usable && o.usable();
  }
  std::vector<std::vector<Simulation>> sims;
  if (all_usable) {
    sims = run_batch(experiments, requests);
  } else {
    for (std::size_t m = 0; m < requests.size(); ++m) {
      std::vector<const Experiment*> runnable;
      for (std::size_t i = 0; i < experiments.size(); ++i)
        if (outcomes[m][i].usable()) runnable.push_back(experiments[i]);
      std::vector<Simulation> ran = runnable.empty() ? std::vector<Simulation>{} : run_batch(runnable, {requests[m]}).front();
      std::vector<Simulation> per(experiments.size());
      std::size_t r = 0;
      for (std::size_t i = 0; i < experiments.size(); ++i) {
        if (outcomes[m][i].usable()) {
          per[i] = std::move(ran[r++]);
        } else {
          for (auto seed : requests[m].seeds)
            per[i].failures.push_back({seed, "sample preparation of " + experiments[i]->id + ": " + outcomes[m][i].search.message});
        }
      }
      sims.push_back(std::move(per));
    }
  }
  for (std::size_t m = 0; m < requests.size(); ++m)
    for (std::size_t i = 0; i < experiments.size(); ++i) {
      const PreparationOutcome& o = outcomes[m][i];
      if (!o.reused) sims[m][i].core_seconds += o.search.core_seconds;
      sims[m][i].preparation = o;
    }
  return sims;
}

}  // namespace granevo::calibration
