#include "granevo/calibration/synthetic.hpp"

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
    const SimulatedBand band = make_band(s.replicates, e.curve.axial_strain);
    if (band.size() != e.curve.size())
      throw InputError("synthetic experiment " + e.id, "the simulation does not cover the strain grid",
                       std::to_string(band.size()) + " of " + std::to_string(e.curve.size()) + " points");
    Curve c;
    for (std::size_t k = 0; k < band.size(); ++k) {
      c.axial_strain.push_back(band.axial_strain[k]);
      c.axial_stress_Pa.push_back(band.stress_mean_Pa[k] + m.stress_noise_Pa * noise());
      if (m.volumetric_strain && band.has_volumetric_strain())
        c.volumetric_strain.push_back(band.volumetric_mean[k] + m.volumetric_noise * noise());
    }
    e.curve = std::move(c);
    e.stress_uncertainty_Pa = m.stress_noise_Pa;
    e.volumetric_strain_uncertainty = e.curve.has_volumetric_strain() ? m.volumetric_noise : 0.0;
    out.experiments.push_back(std::move(e));
  }
  return out;
}

}  // namespace granevo::calibration
