#include "granevo/dem/triaxial.hpp"

#include <cmath>
#include <fstream>
#include <iomanip>
#include <limits>

#include "granevo/dem/deck.hpp"
#include "granevo/geometry/descriptors.hpp"
#include "granevo/error.hpp"
#include "granevo/io/files.hpp"
#include "granevo/seeds.hpp"
#include "triaxial_internal.hpp"

namespace granevo::dem {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

json number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
double number(const json& j, const char* key) {
  const auto it = j.find(key);
  return it != j.end() && it->is_number() ? it->get<double>() : kNaN;
}

json moduli_to_json(const Moduli& m) {
  json secants = json::array();
  for (const auto& s : m.secants) secants.push_back({{"strain", s.strain}, {"modulus_Pa", number(s.modulus_Pa)}});
  json cycles = json::array();
  for (const auto& c : m.cycles)
    cycles.push_back({{"cycle", c.cycle},
                      {"reversal_strain", number(c.reversal_strain)},
                      {"reversal_stress_Pa", number(c.reversal_stress_Pa)},
                      {"turning_strain", number(c.turning_strain)},
                      {"turning_stress_Pa", number(c.turning_stress_Pa)},
                      {"unloading_Pa", number(c.unloading_Pa)},
                      {"reloading_Pa", number(c.reloading_Pa)},
                      {"secant_Pa", number(c.secant_Pa)},
                      {"unloading_points", c.unloading_points},
                      {"reloading_points", c.reloading_points}});
  return {{"small_strain_slope_Pa", number(m.small_strain_slope_Pa)},
          {"initial_slope_Pa", number(m.initial_slope_Pa)},
          {"secants", secants},
          {"hyperbolic_Pa", number(m.hyperbolic_Pa)},
          {"hyperbolic_rms_Pa", number(m.hyperbolic_rms_Pa)},
          {"unload_reload_Pa", number(m.unload_reload_Pa)},
          {"reload_Pa", number(m.reload_Pa)},
          {"cycles", cycles},
          {"window_points", m.window_points},
          {"small_window_points", m.small_window_points}};
}

Moduli moduli_from_json(const json& j) {
  Moduli m;
  m.small_strain_slope_Pa = number(j, "small_strain_slope_Pa");
  m.initial_slope_Pa = number(j, "initial_slope_Pa");
  if (j.contains("secants"))
    for (const auto& s : j["secants"]) m.secants.push_back({number(s, "strain"), number(s, "modulus_Pa")});
  m.hyperbolic_Pa = number(j, "hyperbolic_Pa");
  m.hyperbolic_rms_Pa = number(j, "hyperbolic_rms_Pa");
  m.unload_reload_Pa = number(j, "unload_reload_Pa");
  m.reload_Pa = number(j, "reload_Pa");
  if (j.contains("cycles"))
    for (const auto& c : j["cycles"]) {
      CycleModulus cm;
      cm.cycle = c.value("cycle", 0);
      cm.reversal_strain = number(c, "reversal_strain");
      cm.reversal_stress_Pa = number(c, "reversal_stress_Pa");
      cm.turning_strain = number(c, "turning_strain");
      cm.turning_stress_Pa = number(c, "turning_stress_Pa");
      cm.unloading_Pa = number(c, "unloading_Pa");
      cm.reloading_Pa = number(c, "reloading_Pa");
      cm.secant_Pa = number(c, "secant_Pa");
      cm.unloading_points = c.value("unloading_points", 0);
      cm.reloading_points = c.value("reloading_points", 0);
      m.cycles.push_back(cm);
    }
  m.window_points = j.value("window_points", 0);
  m.small_window_points = j.value("small_window_points", 0);
  return m;
}

std::uint64_t shape_hash(const Particle& p) {
  // FNV-1a over the centres rounded to 1e-9 sphere radii: the same shape gives the same hash.
  std::uint64_t h = 1469598103934665603ULL;
  auto mix = [&](long long v) {
    for (int b = 0; b < 8; ++b) h = (h ^ static_cast<std::uint64_t>((v >> (8 * b)) & 0xff)) * 1099511628211ULL;
  };
  for (const auto& c : p.cluster.centers)
    for (int k = 0; k < 3; ++k) mix(std::llround(c[k] / p.cluster.sphere_radius * 1e9));
  return h;
}


}  // namespace

json TriaxialResult::to_json(bool with_curve) const {
  json stage_list = json::array();
  for (const auto& s : stages)
    stage_list.push_back({{"name", s.name}, {"core_seconds", s.core_seconds}, {"wall_seconds", s.wall_seconds}, {"steps", s.steps}});
  json j = {
      {"status", status},
      {"message", message},
      {"run_dir", run_dir},
      {"log_path", log_path},
      {"seed", seed},
      {"packing_attempts", packing_attempts},
      {"settle_steps", settle_steps},
      {"rejected_packings", rejected_packings},
      {"estimator", estimator},
      {"youngs_modulus_Pa", number(youngs_modulus_Pa)},
      {"youngs_modulus_stderr_Pa", nullptr},
      {"secant_0_25_Pa", number(secant_0_25_Pa)},
      {"secant_0_5_Pa", number(secant_0_5_Pa)},
      {"moduli", moduli_to_json(moduli)},
      {"peak_axial_stress_Pa", number(figures.peak_axial_stress_Pa)},
      {"strain_at_peak", number(figures.strain_at_peak)},
      {"peak_deviator_Pa", number(figures.peak_deviator_Pa)},
      {"final_volumetric_strain", number(figures.final_volumetric_strain)},
      {"lateral_stress_mean_Pa", number(figures.lateral_stress_mean_Pa)},
      {"lateral_stress_max_error", number(figures.lateral_stress_max_error)},
      {"lateral_stress_rms_error", number(figures.lateral_stress_rms_error)},
      {"confining_pressure_measured_Pa", number(confining_pressure_measured_Pa)},
      {"axial_stress_consolidated_Pa", number(axial_stress_consolidated_Pa)},
      {"consolidation_stress_error", number(consolidation_stress_error)},
      {"packing_fraction", number(packing_fraction)},
      {"sample_height_m", number(sample_height_m)},
      {"sample_diameter_m", number(sample_diameter_m)},
      {"max_overlap_ratio", number(max_overlap_ratio)},
      {"servo_gain_scale", servo_gain_scale},
      {"oscillating_walls", oscillating_walls},
      {"kinetic_energy_J", number(kinetic_energy_J)},
      {"rms_speed_m_per_s", number(rms_speed_m_per_s)},
      {"mean_shear_kinetic_energy_J", number(mean_shear_kinetic_energy_J)},
      {"inertial_number", number(inertial_number)},
      {"platen_speed_m_per_s", number(platen_speed_m_per_s)},
      {"clumps", clumps},
      {"spheres", spheres},
      {"timestep_s", number(timestep_s)},
      {"stages", stage_list},
      {"core_seconds", core_seconds},
      {"wall_seconds", wall_seconds},
      {"worker_start_core_seconds", worker_start_core_seconds},
      {"worker_reused", worker_reused},
      {"worker_run", worker_run},
      {"run_wall_seconds", run_wall_seconds},
      {"run_core_seconds", run_core_seconds},
      {"steps", steps},
  };
  if (with_curve) {
    json c = {{"axial_strain", json::array()}, {"axial_stress_Pa", json::array()}, {"lateral_stress_Pa", json::array()},
              {"volumetric_strain", json::array()}, {"packing_fraction", json::array()}, {"phase", json::array()},
              {"cycle", json::array()}};
    const std::vector<int> cycle = cycle_indices(curve);
    for (std::size_t i = 0; i < curve.size(); ++i) {
      c["axial_strain"].push_back(curve.axial_strain[i]);
      c["axial_stress_Pa"].push_back(curve.axial_stress_Pa[i]);
      c["lateral_stress_Pa"].push_back(curve.lateral_stress_Pa[i]);
      c["volumetric_strain"].push_back(curve.volumetric_strain[i]);
      c["packing_fraction"].push_back(curve.packing_fraction[i]);
      c["phase"].push_back(curve.phase[i]);
      c["cycle"].push_back(cycle[i]);
    }
    j["curve"] = c;
  }
  return j;
}

TriaxialResult TriaxialResult::from_json(const json& j) {
  TriaxialResult r;
  r.status = j.value("status", "failed");
  r.message = j.value("message", "");
  r.run_dir = j.value("run_dir", "");
  r.log_path = j.value("log_path", "");
  r.seed = j.value("seed", std::uint64_t{0});
  r.packing_attempts = j.value("packing_attempts", 0);
  r.settle_steps = j.value("settle_steps", 0LL);
  r.rejected_packings = j.value("rejected_packings", std::vector<std::string>{});
  r.estimator = j.value("estimator", "");
  r.youngs_modulus_Pa = number(j, "youngs_modulus_Pa");
  r.secant_0_25_Pa = number(j, "secant_0_25_Pa");
  r.secant_0_5_Pa = number(j, "secant_0_5_Pa");
  if (j.contains("moduli")) r.moduli = moduli_from_json(j["moduli"]);
  r.figures.peak_axial_stress_Pa = number(j, "peak_axial_stress_Pa");
  r.figures.strain_at_peak = number(j, "strain_at_peak");
  r.figures.peak_deviator_Pa = number(j, "peak_deviator_Pa");
  r.figures.final_volumetric_strain = number(j, "final_volumetric_strain");
  r.figures.lateral_stress_mean_Pa = number(j, "lateral_stress_mean_Pa");
  r.figures.lateral_stress_max_error = number(j, "lateral_stress_max_error");
  r.figures.lateral_stress_rms_error = number(j, "lateral_stress_rms_error");
  r.confining_pressure_measured_Pa = number(j, "confining_pressure_measured_Pa");
  r.axial_stress_consolidated_Pa = number(j, "axial_stress_consolidated_Pa");
  r.consolidation_stress_error = number(j, "consolidation_stress_error");
  r.packing_fraction = number(j, "packing_fraction");
  r.sample_height_m = number(j, "sample_height_m");
  r.sample_diameter_m = number(j, "sample_diameter_m");
  r.max_overlap_ratio = number(j, "max_overlap_ratio");
  r.servo_gain_scale = j.value("servo_gain_scale", 1.0);
  r.oscillating_walls = j.value("oscillating_walls", 0);
  r.kinetic_energy_J = number(j, "kinetic_energy_J");
  r.rms_speed_m_per_s = number(j, "rms_speed_m_per_s");
  r.mean_shear_kinetic_energy_J = number(j, "mean_shear_kinetic_energy_J");
  r.inertial_number = number(j, "inertial_number");
  r.platen_speed_m_per_s = number(j, "platen_speed_m_per_s");
  r.clumps = j.value("clumps", 0);
  r.spheres = j.value("spheres", 0);
  r.timestep_s = number(j, "timestep_s");
  if (j.contains("stages"))
    for (const auto& s : j["stages"])
      r.stages.push_back({s.value("name", ""), number(s, "core_seconds"), number(s, "wall_seconds"), s.value("steps", 0LL)});
  r.core_seconds = number(j, "core_seconds");
  r.wall_seconds = number(j, "wall_seconds");
  r.worker_start_core_seconds = j.value("worker_start_core_seconds", 0.0);
  r.worker_reused = j.value("worker_reused", false);
  r.worker_run = j.value("worker_run", 0);
  r.run_wall_seconds = number(j, "run_wall_seconds");
  r.run_core_seconds = number(j, "run_core_seconds");
  r.steps = j.value("steps", 0LL);
  if (j.contains("curve")) {
    const auto& c = j["curve"];
    auto col = [&](const char* k) {
      std::vector<double> v;
      for (const auto& x : c.at(k)) v.push_back(x.is_number() ? x.get<double>() : kNaN);
      return v;
    };
    r.curve.axial_strain = col("axial_strain");
    r.curve.axial_stress_Pa = col("axial_stress_Pa");
    r.curve.lateral_stress_Pa = col("lateral_stress_Pa");
    r.curve.volumetric_strain = col("volumetric_strain");
    r.curve.packing_fraction = col("packing_fraction");
    for (const auto& x : c.at("phase")) r.curve.phase.push_back(x.get<int>());
    if (c.contains("cycle"))
      for (const auto& x : c.at("cycle")) r.curve.cycle.push_back(x.get<int>());
  }
  return r;
}

std::pair<std::string, std::string> load_template(const TriaxialProtocol& protocol) {
  if (protocol.deck.template_path.empty()) return {default_triaxial_template(), "triaxial.in.template"};
  try {
    return {io::read_text(protocol.deck.template_path), protocol.deck.template_path};
  } catch (const io::IoError& e) {
    throw InputError("protocol.deck.template_path", "must name a readable deck template (" + std::string(e.what()) + ")",
                     "'" + protocol.deck.template_path + "'");
  }
}

void check_triaxial_input(const Particle& particle, const TriaxialProtocol& p) {
  p.validate();
  particle.validate();
  const double R = p.particles.sphere_radius_m;
  const double kn = p.normal_stiffness_N_per_m();
  // Mean contact force in a dense packing at pressure p is about p d^2: the overlap it
  // needs must stay well below the overlap limit, or the target cannot be reached cleanly.
  const double overlap = p.loading.confining_pressure_Pa * 4.0 * R * R / kn / R;
  if (overlap > 0.5 * p.packing.max_overlap_ratio)
    throw InputError("protocol.loading.confining_pressure_Pa",
                     "is unreachable with these contacts: the mean contact would overlap by " + to_message(overlap) +
                         " R, more than half of packing.max_overlap_ratio = " + to_message(p.packing.max_overlap_ratio),
                     to_message(p.loading.confining_pressure_Pa));
  const double dt = p.timestep(), critical = std::sqrt(p.sphere_mass_kg() / kn);
  if (dt > 0.3 * critical)
    throw InputError("protocol.numerics.timestep_s",
                     "must be <= 0.3 sqrt(m / k_n) = " + to_message(0.3 * critical) + " s for a stable integration",
                     to_message(dt));
  const CellDesign cell = design_cell(p, particle);
  const geometry::Descriptors d = geometry::describe(particle.cluster);
  const double length = d.extents[0] * R / particle.cluster.sphere_radius;
  if (2.0 * cell.final_apothem_m < 2.0 * length)
    throw InputError("protocol.particles.count",
                     "gives a sample only " + to_message(2.0 * cell.final_apothem_m / length) +
                         " particle lengths wide (need >= 2): use more particles",
                     std::to_string(p.particles.count));
  // Each lateral plate must be wider than a grain or two, or single spheres wedge between
  // plates and a plate's servo loses track (seen with 60 spheres on 12 plates).
  const double plate_width = 2.0 * cell.final_apothem_m * std::tan(M_PI / cell.plates);
  if (plate_width < 1.25 * 2.0 * R)
    throw InputError("protocol.particles.count",
                     "gives lateral plates only " + to_message(plate_width / (2.0 * R)) +
                         " sphere diameters wide (need >= 1.25): use more particles or fewer walls.lateral_plates",
                     std::to_string(p.particles.count));
  const double skin = p.numerics.neighbor_skin_fraction * R;
  const double v_limit = skin / (2.0 * dt);
  const double v_pack = 2.0 * p.packing.compaction_strain_rate_per_s * cell.height_m;
  if (v_pack >= v_limit)
    throw InputError("protocol.packing.compaction_strain_rate_per_s",
                     "moves the platen faster than LIGGGHTS allows (skin / (2 dt) = " + to_message(v_limit) + " m/s)",
                     to_message(p.packing.compaction_strain_rate_per_s));
  // The fastest platen: the base speed of the (insertion-cell-sized, so an upper bound)
  // sample times the fast-rate factor.
  if (p.platen_speed_m_per_s(cell.height_m) * p.loading.fast_rate_factor >= v_limit)
    throw InputError("protocol.loading.strain_rate_per_s",
                     "with rate_rule " + to_string(p.loading.rate_rule) + " and fast_rate_factor " +
                         to_message(p.loading.fast_rate_factor) + " moves the platen faster than LIGGGHTS allows (skin / (2 dt) = " +
                         to_message(v_limit) + " m/s)",
                     to_message(p.loading.strain_rate_per_s));
}

void write_curve_csv(const StressStrainCurve& c, const fs::path& path) {
  io::write_file(path, [&](std::ostream& out) {
    out << "axial_strain,axial_stress_Pa,lateral_stress_Pa,volumetric_strain,packing_fraction,phase,cycle\n";
    out << std::setprecision(10);
    const std::vector<int> cycle = cycle_indices(c);
    for (std::size_t i = 0; i < c.size(); ++i)
      out << c.axial_strain[i] << ',' << c.axial_stress_Pa[i] << ',' << c.lateral_stress_Pa[i] << ','
          << c.volumetric_strain[i] << ',' << c.packing_fraction[i] << ',' << c.phase[i] << ',' << cycle[i] << '\n';
  });
}

namespace detail {

void write_outputs(const TriaxialResult& result, const fs::path& run_dir) {
  io::write_json(run_dir / "result.json", result.to_json(true));
  write_curve_csv(result.curve, run_dir / "stress_strain.csv");
}

json job_to_json(const Particle& particle, const TriaxialProtocol& protocol, std::uint64_t seed, const RunOptions& o) {
  json cluster = {{"sphere_radius", particle.cluster.sphere_radius}, {"centers", json::array()}};
  for (const auto& c : particle.cluster.centers) cluster["centers"].push_back({c.x(), c.y(), c.z()});
  return {{"particle", cluster},
          {"protocol", protocol.to_json()},
          {"seed", seed},
          {"run_dir", fs::absolute(o.run_dir).lexically_normal().string()},
          {"timeout_s", o.timeout_s}};
}

}  // namespace detail

TriaxialResult run_triaxial(const Particle& particle, const TriaxialProtocol& protocol, std::uint64_t seed,
                            const RunOptions& options) {
  if (options.run_dir.empty()) throw InputError("run_dir", "must name a folder for the run's files", "''");
  return options.isolated ? detail::run_isolated(particle, protocol, seed, options)
                          : detail::run_in_process(particle, protocol, seed, options);
}

std::vector<std::uint64_t> replicate_seeds(std::uint64_t base, int count) { return seeds::replicates(base, count); }

json ModulusEstimate::to_json(bool with_curves) const {
  json runs_json = json::array();
  for (const auto& r : runs) runs_json.push_back(r.to_json(with_curves));
  json values = json::array();
  for (double v : values_Pa) values.push_back(number(v));
  return {{"status", status},        {"message", message},         {"youngs_modulus_Pa", number(mean_Pa)},
          {"youngs_modulus_stderr_Pa", number(stderr_Pa)}, {"youngs_modulus_stddev_Pa", number(stddev_Pa)},
          {"seeds", seeds},          {"values_Pa", values},        {"failures", failures},
          {"core_seconds", core_seconds}, {"runs", runs_json}};
}

ModulusEstimate evaluate_modulus(const Particle& particle, const TriaxialProtocol& protocol,
                                 const std::vector<std::uint64_t>& seeds, const ReplicateOptions& options) {
  if (seeds.empty()) throw InputError("seeds", "must list at least one seed", "[]");
  if (options.run.run_dir.empty()) throw InputError("run_dir", "must name a folder for the runs", "''");
  ModulusEstimate e;
  const std::uint64_t shape = shape_hash(particle);
  for (std::uint64_t s : seeds) {
    const std::uint64_t seed = options.common_random_numbers ? s : seeds::for_shape(s, shape);
    RunOptions o = options.run;
    o.run_dir = options.run.run_dir / ("seed_" + std::to_string(seed));
    TriaxialResult r = run_triaxial(particle, protocol, seed, o);
    e.seeds.push_back(seed);
    e.values_Pa.push_back(r.ok() ? r.youngs_modulus_Pa : kNaN);
    e.core_seconds += std::isfinite(r.core_seconds) ? r.core_seconds : 0.0;
    if (!r.ok()) {
      ++e.failures;
      e.message += (e.message.empty() ? "" : "; ") + ("seed " + std::to_string(seed) + ": " + r.message);
    }
    e.runs.push_back(std::move(r));
  }
  const Statistics st = statistics(e.values_Pa);
  e.mean_Pa = st.mean;
  e.stddev_Pa = st.stddev;
  e.stderr_Pa = st.stderr_mean;
  e.status = st.n > 0 ? "ok" : "failed";
  return e;
}

}  // namespace granevo::dem
