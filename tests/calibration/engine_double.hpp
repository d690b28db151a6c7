#pragma once
// TEST DOUBLE of the DEM engine at the run service's seam, used only by tests where the
// engine is not the point (batching, replacement of failed replicates, kill -9 and resume):
// a triaxial job's curve is a formula of its protocol and engine seed, so the whole
// calibration path above it - protocols with effects applied, run identities, the ledger,
// replacement seeds - runs as it does on LIGGGHTS. Not physics; never on the main path.
//   q(eps) = q_u tanh(E eps / q_u), E = 40 MPa sqrt(p / 85 kPa) sqrt(k_t/k_n / 0.2) f_E,
//   q_u = p (0.6 + 3.2 mu) f_q, eps_v = 0.3 eps - (10 + 20 mu) f_d eps^2 (f_*: the seed's factors)
#include <atomic>
#include <cmath>
#include <set>

#include "granevo/calibration/dataset.hpp"
#include "granevo/dem/particle.hpp"
#include "granevo/runs/triaxial_job.hpp"
#include "granevo/seeds.hpp"

namespace granevo::testing {

class EngineDouble : public runs::Executor {
public:
  std::set<std::uint64_t> failing_engine_seeds;  ///< fail for a packing reason
  mutable std::atomic<int> calls{0};

  runs::JobResult execute(const runs::Job& job) const override {
    ++calls;
    const runs::TriaxialRun run = runs::TriaxialRun::from_json(job.spec);
    const auto& p = run.protocol;
    dem::TriaxialResult r;
    r.seed = run.seed;
    r.run_dir = run.run_dir.string();
    r.clumps = p.particles.count;
    r.spheres = p.particles.count * run.particle.spheres();
    r.core_seconds = 1.0 + static_cast<double>(run.seed % 7) * 0.25;
    r.wall_seconds = r.core_seconds;
    r.stages = {{"grow", 0, 0, p.packing.growth_steps}, {"consolidate", 0, 0, 8000}, {"shear", 0, 0, 20000}};
    if (failing_engine_seeds.count(run.seed)) {
      r.status = "failed";
      r.message = "the confining stress was not reached within consolidation.max_time_s = 0.2 s: lateral stress error -0.3";
    } else {
      std::uint64_t state = run.seed;
      auto normal = [&] {  // Box-Muller on SplitMix64
        state = splitmix64(state);
        const double u1 = (static_cast<double>(state >> 11) + 0.5) / 9007199254740992.0;
        state = splitmix64(state);
        const double u2 = (static_cast<double>(state >> 11) + 0.5) / 9007199254740992.0;
        return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
      };
      const double pc = p.loading.confining_pressure_Pa, mu = p.contact.friction, kt = p.contact.tangential_stiffness_ratio;
      const double fe = 1.0 + 0.06 * normal(), fq = 1.0 + 0.06 * normal(), fd = 1.0 + 0.1 * normal();
      const double E = 40e6 * std::sqrt(pc / 85e3) * std::sqrt(kt / 0.2) * fe;
      const double qu = pc * (0.6 + 3.2 * mu) * fq;
      const double step = 4.0 * p.loading.sample_strain;
      for (int i = 0; i * step <= p.loading.final_strain + 1e-12; ++i) {
        const double eps = i * step;
        r.curve.axial_strain.push_back(eps);
        r.curve.axial_stress_Pa.push_back(pc + qu * std::tanh(E * eps / qu) + (i ? 0.005 * qu * normal() : 0.0));
        r.curve.lateral_stress_Pa.push_back(pc);
        r.curve.volumetric_strain.push_back(0.3 * eps - (10.0 + 20.0 * mu) * fd * eps * eps);
        r.curve.packing_fraction.push_back(0.55);
        r.curve.phase.push_back(0);
      }
      r.status = "ok";
      r.youngs_modulus_Pa = E;
    }
    runs::JobResult out;
    out.ok = r.ok();
    out.message = r.message;
    out.core_seconds = r.core_seconds;
    out.wall_seconds = r.wall_seconds;
    out.value = r.to_json(true);
    return out;
  }
};

/// Triangle trimers of 2.5 mm spheres at three pressures, "measured" with the engine double
/// under `measure` (one packing each, engine seeds 9001..), sampled every 0.05 % to 2 %.
template <class Simulate>
calibration::Dataset double_dataset(Simulate simulate_one) {
  calibration::Dataset d;
  d.name = "engine-double";
  geometry::Cluster tri = dem::Particle::from_shape("tri").cluster;
  const double scale = 0.0025 / tri.sphere_radius;
  tri.sphere_radius = 0.0025;
  for (auto& c : tri.centers) c *= scale;
  int i = 0;
  for (double pc : {40e3, 100e3, 200e3}) {
    calibration::Experiment x;
    x.id = "tri_p" + std::to_string(static_cast<int>(pc / 1000)) + "k";
    x.shape = tri;
    x.confining_pressure_Pa = pc;
    x.n_particles = 64;
    x.strain_rate_per_s = 2.0;
    x.file = x.id + ".csv";
    x.stress_uncertainty_Pa = 1000.0;
    for (int k = 0; k <= 40; ++k) x.curve.axial_strain.push_back(0.0005 * k);
    x.curve = simulate_one(x, 9001 + i++);
    d.experiments.push_back(std::move(x));
  }
  return d;
}

}  // namespace granevo::testing
