#include "granevo/calibration/synthetic.hpp"

#include <algorithm>
#include <cmath>
#include <set>
#include <sstream>

#include "granevo/error.hpp"
#include "granevo/geometry/cluster.hpp"
#include "granevo/geometry/shapes.hpp"
#include "granevo/io/json_reader.hpp"

namespace granevo::calibration {

using nlohmann::json;

namespace {

// splitmix64 + Box-Muller: the same noise on every platform for the same seed.
class Normal {
public:
  explicit Normal(std::uint64_t seed) : state_(seed) {}
  double operator()() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u1 = 0.0;
    while (u1 <= 0.0) u1 = uniform();
    const double u2 = uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(2.0 * M_PI * u2);
    has_spare_ = true;
    return r * std::cos(2.0 * M_PI * u2);
  }

private:
  double uniform() {
    std::uint64_t z = (state_ += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    return static_cast<double>(z >> 11) * 0x1.0p-53;
  }
  std::uint64_t state_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace

void MeasurementSpec::validate() const {
  if (!(strain_step > 0.0 && strain_step < 0.1)) throw InputError("measurement.strain_step", "must be in (0, 0.1)", to_message(strain_step));
  if (!(stress_noise_Pa >= 0.0) || !std::isfinite(stress_noise_Pa))
    throw InputError("measurement.stress_noise_Pa", "must be finite and >= 0", to_message(stress_noise_Pa));
  if (!(volumetric_noise >= 0.0) || !std::isfinite(volumetric_noise))
    throw InputError("measurement.volumetric_noise", "must be finite and >= 0", to_message(volumetric_noise));
  if (samples < 1 || samples > 100) throw InputError("measurement.samples", "must be in [1, 100]", std::to_string(samples));
  if (!(packing_fraction_uncertainty >= 0.0 && packing_fraction_uncertainty < 0.1))
    throw InputError("measurement.packing_fraction_uncertainty", "must be in [0, 0.1)", to_message(packing_fraction_uncertainty));
  if (!(cycle_strain_step >= 0.0 && cycle_strain_step < 0.01))
    throw InputError("measurement.cycle_strain_step", "must be in [0, 0.01) (0: strain_step / 5)", to_message(cycle_strain_step));
}

SyntheticSpec synthetic_spec_from_json(const json& j, const std::string& where) {
  if (!j.is_object()) throw InputError(where, "must be an object with name, model, experiments, measurement", j.dump());
  io::JsonReader r(j, where);
  SyntheticSpec s;
  s.name = r.string("name", std::string("synthetic"));
  s.description = r.string("description", std::string());
  if (r.has("model")) s.model = model_from_json(r.raw("model"), where + ".model");
  const json list = r.raw("experiments");
  if (!list.is_array() || list.empty())
    throw InputError(where + ".experiments", "must be a non-empty array of experiments", list.dump());
  std::set<std::string> ids;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string at = where + ".experiments[" + std::to_string(i) + "]";
    io::JsonReader e(list[i], at);
    SyntheticExperiment x;
    x.id = e.string("id");
    if (!ids.insert(x.id).second) throw InputError(at + ".id", "duplicate experiment id", "'" + x.id + "'");
    const json shape = e.raw("shape");
    if (shape.is_string()) {
      const double radius = e.number("sphere_radius_m", 0.0025, [](double v) { return v > 0 && v < 1; }, "must be in (0, 1) m");
      const geometry::Blueprint bp = geometry::named_shape(shape.get<std::string>());
      x.angles = bp.angles();
      x.shape = geometry::build_cluster(bp, radius);
    } else if (shape.is_object()) {
      io::JsonReader sr(shape, at + ".shape");
      const double radius = sr.number("sphere_radius_m", std::nullopt, [](double v) { return v > 0 && v < 1; }, "must be in (0, 1) m");
      if (sr.has("angles")) {
        const auto angles = sr.numbers("angles");
        x.angles = angles;
        x.shape = geometry::build_cluster(geometry::Blueprint::from_angles(angles), radius);
      } else {
        const json c = sr.raw("centers_m");
        if (!c.is_array() || c.empty()) throw InputError(at + ".shape.centers_m", "must be [[x, y, z], ...] (metres)", c.dump());
        x.shape.sphere_radius = radius;
        for (const auto& p : c) {
          if (!p.is_array() || p.size() != 3) throw InputError(at + ".shape.centers_m", "must be [[x, y, z], ...] (metres)", p.dump());
          x.shape.centers.emplace_back(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
        }
      }
      sr.finish();
    } else {
      throw InputError(at + ".shape", "must be a shape name (sphere, tri, rod3, ...) or {sphere_radius_m, centers_m | angles}",
                       shape.dump());
    }
    x.confining_pressure_Pa = e.number("confining_pressure_Pa", std::nullopt, [](double v) { return v > 0 && v < 1e9; }, "must be in (0, 1e9) Pa");
    x.n_particles = static_cast<int>(e.integer("n_particles", std::nullopt, [](long v) { return v >= 1; }, "must be >= 1"));
    x.strain_rate_per_s = e.number("strain_rate_per_s", 1.0, [](double v) { return v > 0; }, "must be > 0");
    x.final_strain = e.number("final_strain", 0.03, [](double v) { return v > 0 && v <= 0.3; }, "must be in (0, 0.3]");
    if (e.has("unload_reload")) {
      const json cycles = e.raw("unload_reload");
      if (!cycles.is_array())
        throw InputError(at + ".unload_reload", "must be an array of cycles {at_strain, amplitude}", cycles.dump());
      for (std::size_t k = 0; k < cycles.size(); ++k) {
        io::JsonReader c(cycles[k], at + ".unload_reload[" + std::to_string(k) + "]");
        PlannedCycle pc;
        pc.at_strain = c.number("at_strain", std::nullopt, [](double v) { return v > 0 && v < 0.3; }, "must be in (0, 0.3)");
        pc.amplitude = c.number("amplitude", std::nullopt, [](double v) { return v > 0 && v < 0.3; }, "must be in (0, 0.3)");
        c.finish();
        if (!(pc.amplitude < pc.at_strain))
          throw InputError(c.path_of("amplitude"), "must be below at_strain " + to_message(pc.at_strain), to_message(pc.amplitude));
        if (!(pc.at_strain < x.final_strain))
          throw InputError(c.path_of("at_strain"), "must be below the experiment's final_strain " + to_message(x.final_strain),
                           to_message(pc.at_strain));
        if (!x.unload_reload.empty() && !(pc.at_strain > x.unload_reload.back().at_strain))
          throw InputError(c.path_of("at_strain"), "must be above the previous cycle's at_strain " +
                           to_message(x.unload_reload.back().at_strain) + " (cycles in loading order)", to_message(pc.at_strain));
        x.unload_reload.push_back(pc);
      }
    }
    e.finish();
    s.experiments.push_back(std::move(x));
  }
  if (r.has("measurement")) {
    io::JsonReader m = r.object("measurement");
    MeasurementSpec& ms = s.measurement;
    ms.strain_step = m.number("strain_step", ms.strain_step);
    ms.stress_noise_Pa = m.number("stress_noise_Pa", ms.stress_noise_Pa);
    ms.volumetric_noise = m.number("volumetric_noise", ms.volumetric_noise);
    ms.volumetric_strain = m.boolean("volumetric_strain", ms.volumetric_strain);
    ms.seed = static_cast<std::uint64_t>(m.integer("seed", static_cast<long>(ms.seed), [](long v) { return v >= 0; }, "must be >= 0"));
    ms.samples = static_cast<int>(m.integer("samples", ms.samples));
    ms.noise_seed = static_cast<std::uint64_t>(m.integer("noise_seed", static_cast<long>(ms.noise_seed), [](long v) { return v >= 0; }, "must be >= 0"));
    ms.initial_packing_fraction = m.boolean("initial_packing_fraction", ms.initial_packing_fraction);
    ms.packing_fraction_uncertainty = m.number("packing_fraction_uncertainty", ms.packing_fraction_uncertainty);
    ms.cycle_strain_step = m.number("cycle_strain_step", ms.cycle_strain_step);
    m.finish();
  }
  r.finish();
  s.measurement.validate();
  return s;
}

Dataset synthesize_dataset(ExperimentSimulator& simulator, const SyntheticSpec& spec) {
  spec.measurement.validate();
  if (spec.experiments.empty()) throw InputError("synthetic.experiments", "must not be empty", "[]");
  const MeasurementSpec& m = spec.measurement;
  Dataset plan;
  plan.name = spec.name;
  for (const auto& x : spec.experiments) {
    Experiment e;
    e.id = x.id;
    e.shape = x.shape;
    e.angles = x.angles;
    e.confining_pressure_Pa = x.confining_pressure_Pa;
    e.n_particles = x.n_particles;
    e.strain_rate_per_s = x.strain_rate_per_s;
    e.file = x.id + ".csv";
    const int n = static_cast<int>(std::floor(x.final_strain / m.strain_step + 1e-9));
    for (int k = 0; k <= n; ++k) {
      e.curve.axial_strain.push_back(k * m.strain_step);
      e.curve.axial_stress_Pa.push_back(x.confining_pressure_Pa);
    }
    // The planned cycle (what the simulator's protocol performs): reversal and lowest strain.
    for (const auto& pc : x.unload_reload) {
      UnloadReloadCycle c;
      c.reversal_strain = pc.at_strain;
      c.reversal_stress_Pa = x.confining_pressure_Pa;
      c.unloading.axial_strain = {pc.at_strain - pc.amplitude};
      c.unloading.axial_stress_Pa = {x.confining_pressure_Pa};
      e.curve.cycles.push_back(c);
    }
    plan.experiments.push_back(std::move(e));
  }
  std::vector<std::uint64_t> seeds;
  for (int k = 0; k < m.samples; ++k) seeds.push_back(m.seed + static_cast<std::uint64_t>(k));
  const std::vector<Simulation> sims = simulator.simulate_all(plan, spec.model, seeds);

  Normal noise(m.noise_seed);
  Dataset out;
  out.name = spec.name;
  std::ostringstream d;
  if (!spec.description.empty()) d << spec.description << " ";
  d << "Synthetic: generated by granevo's DEM engine with the model " << to_json(spec.model).dump() << ", lab packing seeds "
    << m.seed << ".." << m.seed + static_cast<std::uint64_t>(m.samples) - 1 << " (each curve the mean of " << m.samples
    << " packings), readings every " << m.strain_step << " strain, Gaussian noise " << m.stress_noise_Pa
    << " Pa on stress and " << m.volumetric_noise << " on volumetric strain (noise seed " << m.noise_seed << ").";
  out.description = d.str();
  for (std::size_t i = 0; i < plan.experiments.size(); ++i) {
    Experiment e = plan.experiments[i];
    const Simulation& s = sims.at(i);
    if (!s.failures.empty() || static_cast<int>(s.replicates.size()) != m.samples)
      throw InputError("synthetic experiment " + e.id,
                       "a lab run failed (" + (s.failures.empty() ? std::string("missing") : s.failures.front().message) + ")",
                       std::to_string(s.replicates.size()) + " of " + std::to_string(m.samples) + " samples");
    // The measured cycles follow the simulated ones (the same platen history for every lab
    // sample): the reversal becomes a point of the strain grid, the branches are read every
    // cycle_strain_step from it over the range every sample covers.
    std::vector<double> grid = e.curve.axial_strain;
    struct CycleGrid {
      double reversal;
      std::vector<double> unloading, reloading;
    };
    std::vector<CycleGrid> cycle_grids;
    const double dstep = m.cycle_strain_step > 0.0 ? m.cycle_strain_step : m.strain_step / 5.0;
    for (std::size_t k = 0; k < spec.experiments[i].unload_reload.size(); ++k) {
      double reversal = 0.0, lowest = -1.0, top = 1.0;
      for (const auto& r : s.replicates) {
        if (r.cycles.size() <= k)
          throw InputError("synthetic experiment " + e.id, "the simulation did not perform the planned unload-reload cycle",
                           std::to_string(r.cycles.size()) + " cycles");
        const UnloadReloadCycle& rc = r.cycles[k];
        reversal += rc.reversal_strain / static_cast<double>(s.replicates.size());
        lowest = std::max(lowest, rc.lowest_strain());
        top = std::min(top, rc.reloading.empty() ? rc.lowest_strain() : rc.reloading.axial_strain.back());
      }
      for (const auto& r : s.replicates) reversal = std::min(reversal, r.cycles[k].reversal_strain);
      CycleGrid g;
      g.reversal = reversal;
      for (double v = reversal - dstep; v >= lowest - 1e-12 * dstep; v -= dstep) g.unloading.push_back(std::max(v, lowest));
      if (!g.unloading.empty() && g.unloading.back() > lowest + 0.5 * dstep) g.unloading.push_back(lowest);
      const double bottom = g.unloading.empty() ? reversal : g.unloading.back();
      for (double v = bottom + dstep; v <= top + 1e-12 * dstep; v += dstep) g.reloading.push_back(std::min(v, top));
      if (std::find(grid.begin(), grid.end(), reversal) == grid.end()) {
        grid.push_back(reversal);
        std::sort(grid.begin(), grid.end());
      }
      cycle_grids.push_back(std::move(g));
    }
    const SimulatedBand band = make_band(s.replicates, grid);
    if (band.size() != grid.size())
      throw InputError("synthetic experiment " + e.id, "the simulation does not cover the strain grid",
                       std::to_string(band.size()) + " of " + std::to_string(grid.size()) + " points");
    Curve c;
    for (std::size_t k = 0; k < band.size(); ++k) {
      c.axial_strain.push_back(band.axial_strain[k]);
      c.axial_stress_Pa.push_back(band.stress_mean_Pa[k] + m.stress_noise_Pa * noise());
      if (m.volumetric_strain && band.has_volumetric_strain())
        c.volumetric_strain.push_back(band.volumetric_mean[k] + m.volumetric_noise * noise());
    }
    for (std::size_t k = 0; k < cycle_grids.size(); ++k) {
      const CycleGrid& g = cycle_grids[k];
      UnloadReloadCycle planned;
      planned.reversal_strain = g.reversal;
      const auto at = std::find(c.axial_strain.begin(), c.axial_strain.end(), g.reversal);
      planned.reversal_stress_Pa = c.axial_stress_Pa[static_cast<std::size_t>(at - c.axial_strain.begin())];
      planned.unloading.axial_strain = g.unloading;
      planned.reloading.axial_strain = g.reloading;
      // Mean over the samples at every point (cycle_points order without the reversal).
      const std::size_t points = g.unloading.size() + g.reloading.size();
      std::vector<double> sum(points, 0.0), vsum(points, 0.0);
      bool vol = m.volumetric_strain;
      for (const auto& r : s.replicates) {
        std::vector<std::size_t> kept;
        const CyclePoints p = match_cycle_points(r.cycles[k], planned, 0.0, &kept);
        const auto matched = static_cast<std::size_t>(std::count_if(kept.begin(), kept.end(), [](std::size_t j) { return j > 0; }));
        if (matched != points)
          throw InputError("synthetic experiment " + e.id, "a sample's cycle does not cover the cycle grid",
                           std::to_string(matched) + " of " + std::to_string(points) + " points");
        for (std::size_t j = 0; j < kept.size(); ++j)
          if (kept[j] > 0) sum[kept[j] - 1] += p.deviator_Pa[j] / static_cast<double>(s.replicates.size());
        // Volumetric strain along the branches (linear interpolation on each branch).
        const UnloadReloadCycle& rc = r.cycles[k];
        vol = vol && rc.unloading.has_volumetric_strain() && (g.reloading.empty() || rc.reloading.has_volumetric_strain());
        if (vol) {
          std::vector<double> ux{rc.reversal_strain}, uv{*interpolate(band.axial_strain, band.volumetric_mean, g.reversal)};
          ux.insert(ux.end(), rc.unloading.axial_strain.begin(), rc.unloading.axial_strain.end());
          uv.insert(uv.end(), rc.unloading.volumetric_strain.begin(), rc.unloading.volumetric_strain.end());
          std::reverse(ux.begin(), ux.end());
          std::reverse(uv.begin(), uv.end());
          for (std::size_t j = 0; j < g.unloading.size(); ++j)
            vsum[j] += interpolate(ux, uv, g.unloading[j]).value_or(0.0) / static_cast<double>(s.replicates.size());
          for (std::size_t j = 0; j < g.reloading.size(); ++j)
            vsum[g.unloading.size() + j] +=
                interpolate(rc.reloading.axial_strain, rc.reloading.volumetric_strain, g.reloading[j]).value_or(0.0) /
                static_cast<double>(s.replicates.size());
        }
      }
      planned.unloading.axial_stress_Pa.clear();
      planned.reloading.axial_stress_Pa.clear();
      for (std::size_t j = 0; j < points; ++j) {
        const double v = sum[j] + m.stress_noise_Pa * noise();
        (j < g.unloading.size() ? planned.unloading : planned.reloading).axial_stress_Pa.push_back(v);
        if (vol && c.has_volumetric_strain())
          (j < g.unloading.size() ? planned.unloading : planned.reloading)
              .volumetric_strain.push_back(vsum[j] + m.volumetric_noise * noise());
      }
      c.cycles.push_back(std::move(planned));
    }
    e.curve = std::move(c);
    e.stress_uncertainty_Pa = m.stress_noise_Pa;
    e.volumetric_strain_uncertainty = e.curve.has_volumetric_strain() ? m.volumetric_noise : 0.0;
    if (m.initial_packing_fraction) {
      double phi = 0.0;
      int n = 0;
      for (const auto& r : s.replicates)
        if (r.initial_packing_fraction) phi += *r.initial_packing_fraction, ++n;
      if (n != static_cast<int>(s.replicates.size()))
        throw InputError("synthetic experiment " + e.id, "the simulator reported no initial packing fraction",
                         std::to_string(n) + " of " + std::to_string(s.replicates.size()) + " samples");
      e.initial_density = InitialDensity::from_packing_fraction(phi / n + m.packing_fraction_uncertainty * noise(),
                                                                m.packing_fraction_uncertainty);
    }
    out.experiments.push_back(std::move(e));
  }
  return out;
}

}  // namespace granevo::calibration
