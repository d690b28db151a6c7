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
    : library_(std::move(library)), options_(std::move(options)),
      prep_cache_(options_.preparation_cache.empty() && !options_.work_dir.empty() ? options_.work_dir / "preparation.json"
                                                                                   : options_.preparation_cache) {
  options_.validate();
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
  // The measured unload-reload cycle, at its reversal strain and amplitude. The engine
  // performs one cycle per test today (loading.unload_reload); later measured cycles are
  // reported as not simulated by the comparison.
  if (!e.curve.cycles.empty()) {
    const UnloadReloadCycle& c = e.curve.cycles.front();
    j["loading"]["unload_reload"] = {{"enabled", true}, {"at_strain", c.reversal_strain}, {"amplitude", c.amplitude()}};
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

LiggghtsSimulator::Counters LiggghtsSimulator::counters() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return counters_;
}

Simulation LiggghtsSimulator::simulate(const Experiment& experiment, const ModelSpec& model,
                                       const std::vector<std::uint64_t>& seeds) {
  return simulate_prepared({&experiment}, model, seeds).front();
}

std::vector<Simulation> LiggghtsSimulator::simulate_all(const Dataset& dataset, const ModelSpec& model,
                                                        const std::vector<std::uint64_t>& seeds) {
  std::vector<const Experiment*> experiments;
  for (const auto& e : dataset.experiments) experiments.push_back(&e);
  return simulate_prepared(experiments, model, seeds);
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
            out.curve = simulated_curve(r.curve, r.packing_fraction);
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
// kEngineStopsAfterPacking: set once the DEM module has loading.stop_after = "packing"
// (branch engine), which skips the compression altogether.
constexpr bool kEngineStopsAfterPacking = false;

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
  return hex(fnv1a(packing_protocol(full).dump() + "|" + particle_key(particle) + "|seeds " + seeds));
}

std::vector<std::uint64_t> probe_engine_seeds(const Experiment& e, const PreparationOptions& o) {
  std::vector<std::uint64_t> seeds;
  for (auto s : o.probe_seeds) seeds.push_back(engine_seed(e.id, s));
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
  struct ProbeJob {
    std::size_t request;
    std::size_t seed_index;
  };
  std::vector<ProbeJob> jobs;
  for (std::size_t r = 0; r < requests.size(); ++r)
    for (std::size_t k = 0; k < probe_seeds.size(); ++k) jobs.push_back({r, k});
  std::vector<PackingProbe> probes(requests.size());
  for (std::size_t r = 0; r < requests.size(); ++r) {
    probes[r].friction = requests[r].second.at("packing").at("friction").get<double>();
    probes[r].packing_fractions.assign(probe_seeds.size(), std::numeric_limits<double>::quiet_NaN());
  }
  std::vector<double> core(jobs.size(), 0.0);
  std::atomic<std::size_t> next{0};
  std::atomic<int> done{0};
  std::mutex report_mutex;
  auto work = [&] {
    while (true) {
      const std::size_t j = next.fetch_add(1);
      if (j >= jobs.size()) return;
      const auto& [r, k] = jobs[j];
      const Experiment& e = *requests[r].first;
      const json protocol = probe_protocol(requests[r].second, probes[r].friction);
      const std::uint64_t seed = engine_seed(e.id, probe_seeds[k]);
      const auto start = std::chrono::steady_clock::now();
      dem::RunOptions run;
      char name[64];
      std::snprintf(name, sizeof name, "probe_mu%.6g_seed_%llu", probes[r].friction, static_cast<unsigned long long>(seed));
      run.run_dir = options_.work_dir / "preparation" / safe_name(e.id) / name;
      run.isolated = true;
      run.timeout_s = options_.timeout_s;
      run.worker = options_.worker;
      bool ok = false;
      std::string message;
      try {
        const dem::TriaxialResult res = dem::run_triaxial(particle_for(e), dem::TriaxialProtocol::from_json(protocol), seed, run);
        core[j] = std::isfinite(res.core_seconds) ? res.core_seconds : 0.0;
        ok = res.ok() && std::isfinite(res.packing_fraction);
        if (ok) probes[r].packing_fractions[k] = res.packing_fraction;
        else message = res.message.empty() ? "the packing probe failed" : res.message;
      } catch (const std::exception& ex) {
        message = ex.what();
      }
      if (ok && !options_.keep_runs) {
        std::error_code ec;
        fs::remove_all(run.run_dir, ec);
      }
      {
        std::lock_guard<std::mutex> lock(mutex_);
        ++counters_.probe_runs;
        counters_.probe_core_seconds += core[j];
        counters_.core_seconds += core[j];
      }
      const int finished = ++done;
      if (options_.on_run) {
        char what[96];
        std::snprintf(what, sizeof what, " (packing probe, friction %.4g)", probes[r].friction);
        RunReport report{e.id + what, probe_seeds[k], ok, false, ok ? "" : message + " (run folder " + run.run_dir.string() + ")",
                         core[j], std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), finished,
                         static_cast<int>(jobs.size())};
        std::lock_guard<std::mutex> lock(report_mutex);
        options_.on_run(report);
      }
    }
  };
  const int threads = std::max(1, std::min<int>(options_.jobs, static_cast<int>(jobs.size())));
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  for (std::size_t j = 0; j < jobs.size(); ++j) probes[jobs[j].request].core_seconds += core[j];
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

std::vector<Simulation> LiggghtsSimulator::simulate_prepared(const std::vector<const Experiment*>& experiments,
                                                             const ModelSpec& model, const std::vector<std::uint64_t>& seeds) {
  const std::vector<PreparationOutcome> outcomes = prepare(experiments, model);
  std::vector<const Experiment*> runnable;
  for (std::size_t i = 0; i < experiments.size(); ++i)
    if (outcomes[i].usable()) runnable.push_back(experiments[i]);
  std::vector<Simulation> ran = runnable.empty() ? std::vector<Simulation>{} : run_jobs(runnable, model, seeds);
  std::vector<Simulation> sims(experiments.size());
  std::size_t r = 0;
  for (std::size_t i = 0; i < experiments.size(); ++i) {
    const PreparationOutcome& o = outcomes[i];
    if (o.usable()) {
      sims[i] = std::move(ran[r++]);
    } else {
      for (auto seed : seeds)
        sims[i].failures.push_back({seed, "sample preparation of " + experiments[i]->id + ": " + o.search.message});
    }
    if (!o.reused) sims[i].core_seconds += o.search.core_seconds;
    sims[i].preparation = o;
  }
  return sims;
}

}  // namespace granevo::calibration
