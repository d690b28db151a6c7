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
#include "granevo/splitmix.hpp"

namespace granevo::calibration {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::uint64_t fnv1a(const std::string& s) {
  std::uint64_t h = 1469598103934665603ULL;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ULL;
  return h;
}


std::string hex(std::uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

std::string particle_key(const dem::Particle& p) {
  std::string s;
  char buf[80];
  std::snprintf(buf, sizeof buf, "r%.17g", p.cluster.sphere_radius);
  s += buf;
  for (const auto& c : p.cluster.centers) {
    std::snprintf(buf, sizeof buf, ";%.17g,%.17g,%.17g", c.x(), c.y(), c.z());
    s += buf;
  }
  return s;
}

// The engine seed of one replicate: the user's seed mixed with the experiment id, so that
// experiments do not share packings (their seed noise is then independent, as the misfit
// assumes) while every model sees the same packing seed per experiment (common random numbers).
std::uint64_t engine_seed(const std::string& experiment_id, std::uint64_t seed) {
  return splitmix64(seed ^ fnv1a(experiment_id)) % 4000000000ULL + 1;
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
}

LiggghtsSimulator::LiggghtsSimulator(EffectLibrary library, LiggghtsSimulatorOptions options)
    : library_(std::move(library)), options_(std::move(options)) {
  options_.validate();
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
}

LiggghtsSimulator::Counters LiggghtsSimulator::counters() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return counters_;
}

Simulation LiggghtsSimulator::simulate(const Experiment& experiment, const ModelSpec& model,
                                       const std::vector<std::uint64_t>& seeds) {
  return run_jobs({&experiment}, model, seeds).front();
}

std::vector<Simulation> LiggghtsSimulator::simulate_all(const Dataset& dataset, const ModelSpec& model,
                                                        const std::vector<std::uint64_t>& seeds) {
  std::vector<const Experiment*> experiments;
  for (const auto& e : dataset.experiments) experiments.push_back(&e);
  return run_jobs(experiments, model, seeds);
}

std::vector<Simulation> LiggghtsSimulator::run_jobs(const std::vector<const Experiment*>& experiments, const ModelSpec& model,
                                                    const std::vector<std::uint64_t>& seeds) {
  // Protocols first, in this thread: a model the simulator cannot accept throws here.
  struct Prepared {
    dem::Particle particle;
    dem::TriaxialProtocol protocol;
    std::string key;  // protocol + particle
    fs::path dir;
  };
  std::vector<Prepared> prepared;
  for (const Experiment* e : experiments) {
    Prepared p{particle_for(*e), protocol_for(*e, model), "", {}};
    p.key = p.protocol.to_json().dump() + "|" + particle_key(p.particle);
    std::string safe_id = e->id;
    for (auto& c : safe_id)
      if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.')) c = '_';
    p.dir = options_.work_dir / safe_id / hex(fnv1a(p.key));
    prepared.push_back(std::move(p));
  }
  std::vector<Job> jobs;
  for (std::size_t i = 0; i < experiments.size(); ++i)
    for (std::size_t k = 0; k < seeds.size(); ++k) jobs.push_back({i, k, seeds[k]});
  std::vector<Outcome> outcomes(jobs.size());
  std::vector<bool> cached(jobs.size(), false);

  std::atomic<std::size_t> next{0};
  std::atomic<int> done{0};
  std::mutex report_mutex;
  auto work = [&] {
    while (true) {
      const std::size_t j = next.fetch_add(1);
      if (j >= jobs.size()) return;
      const Job& job = jobs[j];
      const Experiment& e = *experiments[job.experiment];
      const Prepared& p = prepared[job.experiment];
      const std::uint64_t seed = engine_seed(e.id, job.seed);
      const std::string key = p.key + "|seed " + std::to_string(seed);
      const auto start = std::chrono::steady_clock::now();
      bool hit = false;
      if (options_.cache) {
        std::lock_guard<std::mutex> lock(mutex_);
        if (auto it = cache_.find(key); it != cache_.end()) {
          outcomes[j] = it->second;
          outcomes[j].core_seconds = 0.0;
          hit = true;
          ++counters_.cache_hits;
        }
      }
      if (!hit) {
        Outcome out;
        dem::RunOptions run;
        run.run_dir = p.dir / ("seed_" + std::to_string(seed));
        run.isolated = true;
        run.timeout_s = options_.timeout_s;
        run.worker = options_.worker;
        try {
          const dem::TriaxialResult r = dem::run_triaxial(p.particle, p.protocol, seed, run);
          out.core_seconds = std::isfinite(r.core_seconds) ? r.core_seconds : 0.0;
          if (r.ok()) {
            out.curve = loading_curve(r.curve.axial_strain, r.curve.axial_stress_Pa, r.curve.volumetric_strain, r.curve.phase);
            out.ok = out.curve.size() >= 2;
            if (!out.ok) out.message = "the run returned fewer than 2 loading samples";
          } else {
            out.message = r.message.empty() ? "the triaxial test failed" : r.message;
          }
        } catch (const std::exception& ex) {
          out.message = ex.what();
        }
        if (!out.message.empty()) out.message += " (run folder " + run.run_dir.string() + ")";
        {
          std::lock_guard<std::mutex> lock(mutex_);
          ++counters_.runs;
          counters_.core_seconds += out.core_seconds;
          if (!out.ok) ++counters_.failures;
          if (out.ok && options_.cache) cache_[key] = out;
        }
        if (out.ok && !options_.keep_runs) {
          std::error_code ec;
          fs::remove_all(run.run_dir, ec);
        }
        outcomes[j] = std::move(out);
      }
      cached[j] = hit;
      const int finished = ++done;
      if (options_.on_run) {
        RunReport report{e.id,
                         job.seed,
                         outcomes[j].ok,
                         hit,
                         outcomes[j].message,
                         outcomes[j].core_seconds,
                         std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(),
                         finished,
                         static_cast<int>(jobs.size())};
        std::lock_guard<std::mutex> lock(report_mutex);
        options_.on_run(report);
      }
    }
  };
  const int threads = std::max(1, std::min<int>(options_.jobs, static_cast<int>(jobs.size())));
  if (threads == 1) {
    work();
  } else {
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) pool.emplace_back(work);
    for (auto& t : pool) t.join();
  }
  // Tidy: drop the model folders that only held removed successful runs.
  if (!options_.keep_runs)
    for (const auto& p : prepared) {
      std::error_code ec;
      if (fs::is_directory(p.dir, ec) && fs::is_empty(p.dir, ec)) fs::remove(p.dir, ec);
    }

  std::vector<Simulation> sims(experiments.size());
  for (std::size_t j = 0; j < jobs.size(); ++j) {
    Simulation& s = sims[jobs[j].experiment];
    s.core_seconds += outcomes[j].core_seconds;
    if (outcomes[j].ok) {
      s.replicates.push_back(std::move(outcomes[j].curve));
      s.seeds.push_back(jobs[j].seed);
    } else {
      s.failures.push_back({jobs[j].seed, outcomes[j].message});
    }
  }
  return sims;
}

}  // namespace granevo::calibration
