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
    : library_(std::move(library)), options_(std::move(options)) {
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

dem::TriaxialProtocol LiggghtsSimulator::protocol_for(const Experiment& e, const ModelSpec& model) const {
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
  return dem::TriaxialProtocol::from_json(full);
}

std::string LiggghtsSimulator::check(const Experiment& experiment, const ModelSpec& model) {
  try {
    dem::check_triaxial_input(particle_for(experiment), protocol_for(experiment, model));
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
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
  return run_batch({&experiment}, {{model, seeds}}).front().front();
}

std::vector<Simulation> LiggghtsSimulator::simulate_all(const Dataset& dataset, const ModelSpec& model,
                                                        const std::vector<std::uint64_t>& seeds) {
  std::vector<const Experiment*> experiments;
  for (const auto& e : dataset.experiments) experiments.push_back(&e);
  return run_batch(experiments, {{model, seeds}}).front();
}

std::vector<std::vector<Simulation>> LiggghtsSimulator::simulate_batch(const Dataset& dataset,
                                                                       const std::vector<SimulationRequest>& requests) {
  std::vector<const Experiment*> experiments;
  for (const auto& e : dataset.experiments) experiments.push_back(&e);
  return run_batch(experiments, requests);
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
        slot.curve = loading_curve(t.curve.axial_strain, t.curve.axial_stress_Pa, t.curve.volumetric_strain, t.curve.phase);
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
