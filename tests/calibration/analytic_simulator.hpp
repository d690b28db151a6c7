#pragma once
// TEST DOUBLE, used only by the calibration tests: a cheap analytic stand-in for the DEM
// engine, to exercise the comparison, calibration and selection logic with known answers.
// It is not physics and never runs on the main path; the engine implements
// ExperimentSimulator in the dem module (issue 6, part 2).
//
// Curve of one "packing": q(eps) = q_u tanh(E eps / q_u), eps_v = 0.4 eps - 12 f_d eps^2,
// with E = 25 MPa (sigma_c / 85 kPa)^0.5 f_E, q_u = 1.2 sigma_c f_q; f_E, f_q, f_d are the
// seed's packing factors (1 + seed_sd N(0, 1)), plus point jitter. Effects (names, params):
//   stiffening {factor}:            E   *= 1 + factor
//   strengthening {ratio}:          q_u *= 1 + ratio
//   dilatancy {rate}:               eps_v -= rate eps^2
//   pressure_stiffening {amplitude, exponent}: E *= 1 + amplitude ((sigma_c / 85 kPa)^exponent - 1)
#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <set>
#include <string>

#include "granevo/calibration/diagnosis.hpp"
#include "granevo/calibration/simulator.hpp"

namespace granevo::testing {

using namespace granevo::calibration;

inline EffectParameter param(const std::string& name, double def, double lo, double hi,
                             ParameterScale scale = ParameterScale::Linear) {
  return {name, "1", "", def, lo, hi, scale, ""};
}

inline std::vector<EffectDescription> analytic_effects() {
  std::vector<EffectDescription> e(4);
  e[0].name = "stiffening";
  e[0].description = "scales the small-strain modulus";
  e[0].fragment = "stiffening.liggghts";
  e[0].signatures = {"small_strain_modulus", "unload_reload_modulus"};
  e[0].parameters = {param("factor", 0.0, 0.0, 1.0)};
  e[1].name = "strengthening";
  e[1].description = "scales the strength";
  e[1].fragment = "strengthening.liggghts";
  e[1].signatures = {"peak_stress", "large_strain_stress"};
  e[1].parameters = {param("ratio", 0.0, 0.0, 1.0)};
  e[2].name = "dilatancy";
  e[2].description = "adds dilation";
  e[2].fragment = "dilatancy.liggghts";
  e[2].signatures = {"volumetric_strain"};
  e[2].parameters = {param("rate", 0.0, 0.0, 20.0)};
  e[3].name = "pressure_stiffening";
  e[3].description = "modulus with a pressure exponent";
  e[3].fragment = "pressure_stiffening.liggghts";
  e[3].signatures = {"small_strain_modulus", "pressure_dependence"};
  e[3].parameters = {param("amplitude", 0.0, 0.0, 1.0), param("exponent", 1.0, 0.0, 2.0)};
  return e;
}

class AnalyticSimulator : public ExperimentSimulator {
public:
  double seed_sd = 0.08;
  double jitter_rel = 0.01;
  double strain_step = 0.0005;
  std::set<std::uint64_t> failing_seeds;
  int calls = 0;
  /// Seed scatter grows as sqrt(300 / n_particles) (a packing's scatter variance ~ 1/size),
  /// and the modulus is biased by size_bias x (300 / n - 1): smaller "packings" for the
  /// staged diagnosis's screening design behave like smaller packings.
  bool size_effects = false;
  double size_bias = 0.05;
  /// Effects whose parameters change the "packing" (the seed's factors are redrawn for every
  /// parameter value), like an effect applied while the packing is made; the others act
  /// on the same packing (perfect common random numbers).
  std::set<std::string> repacking_effects;
  long runs = 0;  ///< replicate curves made

  Simulation simulate(const Experiment& x, const ModelSpec& model, const std::vector<std::uint64_t>& seeds) override {
    ++calls;
    auto p = [&](const std::string& effect, const std::string& name, double off) {
      const EffectSetting* s = model.find(effect);
      if (!s) return off;
      auto it = s->parameters.find(name);
      return it == s->parameters.end() ? off : it->second;
    };
    const double pc = x.confining_pressure_Pa;
    const double stiff = p("stiffening", "factor", 0.0);
    const double strong = p("strengthening", "ratio", 0.0);
    const double dil = p("dilatancy", "rate", 0.0);
    const double amp = p("pressure_stiffening", "amplitude", 0.0), ex = p("pressure_stiffening", "exponent", 1.0);
    const double last = x.curve.axial_strain.empty() ? 0.04 : std::max(0.04, x.curve.axial_strain.back());
    Simulation sim;
    const double size = size_effects ? 300.0 / std::max(1, x.n_particles) : 1.0;
    const double sd = seed_sd * std::sqrt(size);
    std::uint64_t repack = 0;
    for (const auto& e : model.effects)
      if (repacking_effects.count(e.effect))
        for (const auto& [name, v] : e.parameters) repack ^= std::hash<double>{}(v) + std::hash<std::string>{}(name);
    for (auto seed : seeds) {
      if (failing_seeds.count(seed)) {
        sim.failures.push_back({seed, "deliberate failure"});
        continue;
      }
      ++runs;
      std::mt19937_64 rng(seed * 1000003ULL + std::hash<std::string>{}(x.id) +
                          (size_effects ? static_cast<std::uint64_t>(x.n_particles) * 7919ULL : 0ULL) + repack);
      std::normal_distribution<double> n01(0.0, 1.0);
      const double fe = 1.0 + sd * n01(rng), fq = 1.0 + sd * n01(rng), fd = 1.0 + 2.0 * sd * n01(rng);
      const double bias = size_effects ? 1.0 + size_bias * (size - 1.0) : 1.0;
      const double e_mod = 25e6 * bias * std::sqrt(pc / 85e3) * fe * (1.0 + stiff) * (1.0 + amp * (std::pow(pc / 85e3, ex) - 1.0));
      const double qu = 1.2 * pc * fq * (1.0 + strong);
      Curve c;
      const int n = static_cast<int>(std::ceil(last * 1.0001 / strain_step));
      for (int i = 0; i <= n; ++i) {
        const double eps = i * strain_step;
        c.axial_strain.push_back(eps);
        c.axial_stress_Pa.push_back(pc + qu * std::tanh(e_mod * eps / qu) + jitter_rel * qu * n01(rng) * (i > 0));
        c.volumetric_strain.push_back(0.4 * eps - (12.0 * fd + dil) * eps * eps + 1e-4 * n01(rng) * (i > 0));
      }
      sim.replicates.push_back(std::move(c));
      sim.seeds.push_back(seed);
      sim.core_seconds += 1.0;
    }
    return sim;
  }
};

/// A dataset "measured" with the analytic model: each experiment is one packing (a seed not
/// used by the calibration seeds) sampled every 0.1 % strain, plus Gaussian measurement noise.
inline Dataset synthetic_dataset(AnalyticSimulator& sim, const ModelSpec& truth, bool volumetric,
                                 double stress_noise_Pa = 300.0, std::uint64_t seed_base = 100000) {
  Dataset d;
  d.name = "synthetic";
  const std::vector<double> pressures = {40e3, 60e3, 85e3, 120e3, 170e3, 40e3, 85e3, 170e3};
  std::mt19937_64 rng(seed_base);
  std::normal_distribution<double> noise(0.0, stress_noise_Pa);
  for (std::size_t i = 0; i < pressures.size(); ++i) {
    Experiment x;
    x.id = std::string("exp").append(std::to_string(i));
    x.shape.sphere_radius = 0.0025;
    x.shape.centers = {{0, 0, 0}, {0, 0, 0.005}};
    if (i % 2) x.shape.centers.push_back({0, 0, 0.01});
    x.confining_pressure_Pa = pressures[i];
    x.n_particles = 300;
    x.strain_rate_per_s = 1.0;
    x.file = x.id + ".csv";
    x.stress_uncertainty_Pa = stress_noise_Pa;
    const Simulation s = sim.simulate(x, truth, {seed_base + i});
    Curve measured;
    for (int k = 0; k <= 40; ++k) {
      const double eps = 0.001 * k;
      measured.axial_strain.push_back(eps);
      measured.axial_stress_Pa.push_back(*interpolate(s.replicates[0].axial_strain, s.replicates[0].axial_stress_Pa, eps) +
                                         (k > 0 ? noise(rng) : 0.0));
      if (volumetric)
        measured.volumetric_strain.push_back(
            *interpolate(s.replicates[0].axial_strain, s.replicates[0].volumetric_strain, eps));
    }
    x.curve = measured;
    d.experiments.push_back(std::move(x));
  }
  return d;
}

/// Compass search on [0, 1]^d, for tests only (the driver uses CMA-ES): tries +-step along
/// every axis in one batch, moves to the best improvement, halves the step otherwise.
inline MinimiserResult compass_search(const BatchObjective& f, const std::vector<double>& x0, int budget) {
  MinimiserResult r;
  r.best_x = x0;
  r.best_value = f({x0})[0];
  r.evaluations = 1;
  double step = 0.25;
  const std::size_t d = x0.size();
  while (r.evaluations + static_cast<int>(2 * d) <= budget && step > 1e-4) {
    std::vector<std::vector<double>> batch;
    for (std::size_t i = 0; i < d; ++i)
      for (double sign : {-1.0, 1.0}) {
        auto x = r.best_x;
        x[i] = std::clamp(x[i] + sign * step, 0.0, 1.0);
        batch.push_back(x);
      }
    const auto values = f(batch);
    r.evaluations += static_cast<int>(batch.size());
    const auto best = std::min_element(values.begin(), values.end()) - values.begin();
    if (values[static_cast<std::size_t>(best)] < r.best_value) {
      r.best_value = values[static_cast<std::size_t>(best)];
      r.best_x = batch[static_cast<std::size_t>(best)];
    } else {
      step /= 2.0;
    }
  }
  return r;
}

}  // namespace granevo::testing
