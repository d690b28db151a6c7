#include "granevo/calibration/comparison.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cstdio>
#include <iterator>
#include <limits>
#include <cmath>
#include <numbers>
#include <random>

#include "granevo/calibration/preparation.hpp"
#include "granevo/error.hpp"

namespace granevo::calibration {

using nlohmann::json;

namespace {

json opt(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }

double rms(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  double s = 0.0;
  for (double x : v) s += x * x;
  return std::sqrt(s / static_cast<double>(v.size()));
}

double mean(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  double s = 0.0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}

struct Bin {
  double lower, upper;
  std::vector<std::size_t> points;  // indices into the band
};

// Assigns every band point to one bin; empty bins are dropped.
std::vector<Bin> make_bins(const std::vector<double>& strain, const std::vector<double>& edges) {
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<Bin> bins;
  bins.push_back({-inf, edges.front(), {}});
  for (std::size_t j = 0; j + 1 < edges.size(); ++j) bins.push_back({edges[j], edges[j + 1], {}});
  bins.push_back({edges.back(), inf, {}});
  for (std::size_t i = 0; i < strain.size(); ++i) {
    const double s = strain[i];
    std::size_t b = 0;
    if (s < edges.front()) {
      b = 0;
    } else if (s > edges.back()) {
      b = bins.size() - 1;
    } else {
      const auto it = std::upper_bound(edges.begin(), edges.end(), s);
      b = std::min<std::size_t>(static_cast<std::size_t>(it - edges.begin()), edges.size() - 1);
    }
    bins[b].points.push_back(i);
  }
  std::erase_if(bins, [](const Bin& b) { return b.points.empty(); });
  return bins;
}

double bin_mean(const std::vector<double>& values, const Bin& bin) {
  double s = 0.0;
  for (auto i : bin.points) s += values[i];
  return s / static_cast<double>(bin.points.size());
}

// Propagates independent Gaussian noise of sd `sigma` on every value into an estimator by
// repeated draws (fixed seed, so a comparison is reproducible); 0 when sigma is 0.
double noise_sd(const std::vector<double>& y, double sigma, int draws,
                const std::function<std::optional<double>(const std::vector<double>&)>& estimate) {
  if (!(sigma > 0.0) || draws < 2) return 0.0;
  std::mt19937_64 rng(0x9e3779b97f4a7c15ULL);
  std::normal_distribution<double> normal(0.0, sigma);
  std::vector<double> values;
  std::vector<double> noisy(y.size());
  for (int d = 0; d < draws; ++d) {
    for (std::size_t i = 0; i < y.size(); ++i) noisy[i] = y[i] + normal(rng);
    if (auto v = estimate(noisy)) values.push_back(*v);
  }
  return sample_stats(values).sd;
}

// noise_sd and z of a scalar comparison from a replicate sd (seed scatter of one replicate).
void set_scalar_noise(ScalarComparison& s, double replicate_sd, double sample_factor) {
  s.noise_sd.reset();
  s.z.reset();
  if (!s.measured || *s.measured == 0.0 || !s.rel_error || s.simulated.n < 2) return;
  const double var = replicate_sd * replicate_sd * (1.0 / s.simulated.n + sample_factor) +
                     s.measurement_sd * s.measurement_sd;
  if (!(var > 0.0)) return;
  s.noise_sd = std::sqrt(var) / std::fabs(*s.measured);
  s.z = *s.rel_error / *s.noise_sd;
}

ScalarComparison compare_scalar(std::optional<double> measured, const std::vector<double>& replicate_values,
                                double measured_noise_sd, double sample_factor) {
  ScalarComparison s;
  s.measured = measured;
  s.simulated = sample_stats(replicate_values);
  s.measurement_sd = measured_noise_sd;
  if (!measured || *measured == 0.0 || s.simulated.n == 0) return s;
  s.rel_error = (s.simulated.mean - *measured) / *measured;
  set_scalar_noise(s, s.simulated.sd, sample_factor);
  return s;
}

// Replaces every scalar's replicate sd by the coefficient of variation pooled over them
// (weights n - 1) times its own simulated mean.
void pool_scalar_noise(const std::vector<ScalarComparison*>& scalars, double sample_factor) {
  double sum = 0.0, dof = 0.0;
  for (const ScalarComparison* s : scalars) {
    if (s->simulated.n < 2 || s->simulated.mean == 0.0) continue;
    sum += (s->simulated.n - 1) * std::pow(s->simulated.sd / s->simulated.mean, 2);
    dof += s->simulated.n - 1;
  }
  if (!(dof > 0.0)) return;
  const double cv = std::sqrt(sum / dof);
  for (ScalarComparison* s : scalars) {
    if (s->simulated.n == 0) continue;
    s->pooled_sd = cv * std::fabs(s->simulated.mean);
    set_scalar_noise(*s, *s->pooled_sd, sample_factor);
  }
}

void pool_scalar_noise(std::vector<ExperimentComparison>& experiments, ScalarComparison ExperimentComparison::*member,
                       double sample_factor) {
  std::vector<ScalarComparison*> scalars;
  for (auto& e : experiments) scalars.push_back(&(e.*member));
  pool_scalar_noise(scalars, sample_factor);
}

// The packing fraction's noise and z from a replicate sd (absolute, not relative).
void set_packing_noise(PackingComparison& p, double replicate_sd, double sample_factor, double z_threshold) {
  p.noise_sd.reset();
  p.z.reset();
  p.differs = false;
  if (!p.measured || p.simulated.n == 0) return;
  p.difference = p.simulated.mean - *p.measured;
  const double k = static_cast<double>(p.simulated.n);
  const double var = (p.simulated.n >= 2 ? replicate_sd * replicate_sd * (1.0 / k + sample_factor) : 0.0) +
                     p.measured_uncertainty * p.measured_uncertainty;
  if (!(var > 0.0)) return;
  p.noise_sd = std::sqrt(var);
  p.z = *p.difference / *p.noise_sd;
  p.differs = std::fabs(*p.z) > z_threshold;
}

PackingComparison compare_packing(const Experiment& experiment, const SimulatedBand& band, double sample_factor,
                                  double z_threshold) {
  PackingComparison p;
  std::vector<double> phi;
  for (const auto& r : band.replicates)
    if (r.initial_packing_fraction) phi.push_back(*r.initial_packing_fraction);
  p.simulated = sample_stats(phi);
  if (experiment.initial_density) {
    p.measured = experiment.initial_density->packing_fraction();
    p.measured_uncertainty = experiment.initial_density->packing_fraction_uncertainty();
  }
  set_packing_noise(p, p.simulated.sd, sample_factor, z_threshold);
  return p;
}

// One measured cycle read on every replicate at the points all of them cover.
struct CycleMatch {
  std::vector<double> strain;                     // common points
  std::vector<double> measured_q;
  std::vector<std::vector<double>> replicate_q;  // per replicate, at the common points
  int n_measured = 0;
  std::string note;
};

CycleMatch match_cycle(const Experiment& experiment, const SimulatedBand& band, std::size_t k) {
  CycleMatch m;
  const UnloadReloadCycle& measured = experiment.curve.cycles.at(k);
  const double sigma_c = experiment.confining_pressure_Pa;
  const CyclePoints mp = cycle_points(measured, sigma_c);
  m.n_measured = static_cast<int>(mp.axial_strain.size());
  if (band.replicates.empty()) {
    m.note = "no simulated replicate";
    return m;
  }
  std::vector<CyclePoints> matched;
  std::vector<std::vector<std::size_t>> kept;
  for (const auto& r : band.replicates) {
    if (r.cycles.size() <= k) {
      m.note = "the simulation did not perform cycle " + std::to_string(k + 1) + " (a replicate has " +
               std::to_string(r.cycles.size()) + ")";
      return m;
    }
    std::vector<std::size_t> kp;
    matched.push_back(match_cycle_points(r.cycles[k], measured, sigma_c, &kp));
    kept.push_back(std::move(kp));
  }
  std::vector<std::size_t> common = kept.front();
  for (std::size_t r = 1; r < kept.size(); ++r) {
    std::vector<std::size_t> both;
    std::set_intersection(common.begin(), common.end(), kept[r].begin(), kept[r].end(), std::back_inserter(both));
    common = std::move(both);
  }
  for (std::size_t i : common) {
    m.strain.push_back(mp.axial_strain[i]);
    m.measured_q.push_back(mp.deviator_Pa[i]);
  }
  for (std::size_t r = 0; r < matched.size(); ++r) {
    std::vector<double> q;
    std::size_t j = 0;
    for (std::size_t i : common) {
      while (kept[r][j] != i) ++j;
      q.push_back(matched[r].deviator_Pa[j]);
    }
    m.replicate_q.push_back(std::move(q));
  }
  return m;
}

}  // namespace

std::vector<StrainWindow> default_windows() {
  return {{"small", 0.0, 0.005}, {"mid", 0.005, 0.02}, {"large", 0.02, 0.04}};
}

std::optional<double> least_squares_slope(const std::vector<double>& strain, const std::vector<double>& y,
                                          double lower, double upper) {
  double n = 0.0, sx = 0.0, sy = 0.0;
  for (std::size_t i = 0; i < strain.size() && i < y.size(); ++i)
    if (strain[i] >= lower && strain[i] <= upper) n += 1.0, sx += strain[i], sy += y[i];
  if (n < 2.0) return std::nullopt;
  const double mx = sx / n, my = sy / n;
  double sxx = 0.0, sxy = 0.0;
  for (std::size_t i = 0; i < strain.size() && i < y.size(); ++i)
    if (strain[i] >= lower && strain[i] <= upper) {
      sxx += (strain[i] - mx) * (strain[i] - mx);
      sxy += (strain[i] - mx) * (y[i] - my);
    }
  if (!(sxx > 0.0)) return std::nullopt;
  return sxy / sxx;
}

std::optional<double> unload_reload_modulus(const std::vector<double>& strain, const std::vector<double>& q) {
  if (strain.size() < 3 || q.size() != strain.size()) return std::nullopt;
  const double inf = std::numeric_limits<double>::infinity();
  return least_squares_slope(strain, q, -inf, inf);
}

ModulusEstimator least_squares_modulus(double lower, double upper) {
  if (!(std::isfinite(lower) && std::isfinite(upper) && upper > lower))
    throw InputError("modulus window", "must have finite lower < upper", to_message(lower) + ", " + to_message(upper));
  return [lower, upper](const std::vector<double>& strain, const std::vector<double>& q) {
    return least_squares_slope(strain, q, lower, upper);
  };
}

void ComparisonOptions::validate() const {
  for (std::size_t i = 0; i < windows.size(); ++i) {
    const auto& w = windows[i];
    const std::string where = "comparison.windows[" + std::to_string(i) + "]";
    if (w.name.empty()) throw InputError(where + ".name", "must not be empty", "''");
    if (!(std::isfinite(w.lower) && std::isfinite(w.upper) && w.upper > w.lower))
      throw InputError(where, "needs finite lower < upper", to_message(w.lower) + ", " + to_message(w.upper));
    for (std::size_t j = 0; j < i; ++j)
      if (windows[j].name == w.name) throw InputError(where + ".name", "must be unique", "'" + w.name + "'");
  }
  if (!modulus) throw InputError("comparison.modulus", "must be set", "an empty estimator");
  const auto& e = misfit.bin_edges;
  if (e.size() < 2) throw InputError("comparison.misfit.bin_edges", "needs at least 2 edges", std::to_string(e.size()));
  for (std::size_t i = 0; i < e.size(); ++i) {
    if (!std::isfinite(e[i])) throw InputError("comparison.misfit.bin_edges[" + std::to_string(i) + "]", "must be finite", to_message(e[i]));
    if (i > 0 && !(e[i] > e[i - 1]))
      throw InputError("comparison.misfit.bin_edges[" + std::to_string(i) + "]", "must increase strictly", to_message(e[i]));
  }
  if (!(misfit.measured_sample_variance_factor >= 0.0 && std::isfinite(misfit.measured_sample_variance_factor)))
    throw InputError("comparison.misfit.measured_sample_variance_factor", "must be finite and >= 0",
                     to_message(misfit.measured_sample_variance_factor));
  if (misfit.correlation_shrinkage && !(*misfit.correlation_shrinkage >= 0.0 && *misfit.correlation_shrinkage <= 1.0))
    throw InputError("comparison.misfit.correlation_shrinkage", "must be in [0, 1]", to_message(*misfit.correlation_shrinkage));
  if (!(misfit.pooling_scale_floor >= 0.0 && misfit.pooling_scale_floor <= 1.0))
    throw InputError("comparison.misfit.pooling_scale_floor", "must be in [0, 1]", to_message(misfit.pooling_scale_floor));
  if (!(misfit.variance_floor_rel > 0.0 && std::isfinite(misfit.variance_floor_rel)))
    throw InputError("comparison.misfit.variance_floor_rel", "must be finite and > 0", to_message(misfit.variance_floor_rel));
  if (noise_draws < 0) throw InputError("comparison.noise_draws", "must be >= 0", std::to_string(noise_draws));
  if (!(packing_z_threshold > 0.0))
    throw InputError("comparison.packing_z_threshold", "must be > 0", to_message(packing_z_threshold));
  if (min_cycle_points < 3) throw InputError("comparison.min_cycle_points", "must be >= 3", std::to_string(min_cycle_points));
}

namespace {

// The misfit's features of one experiment (bin means of the deviator and, where both sides
// have it, of the volumetric strain), before the noise model is applied.
struct MisfitFeatures {
  std::vector<std::string> keys;  // observable and bin, to pool experiments with the same bins
  Eigen::MatrixXd samples;        // K x m replicate bin means
  Eigen::VectorXd residual, scale, measurement_var, floor_var;
  std::vector<MisfitBin> bins;
  int k = 0;
};

MisfitFeatures misfit_features(const Experiment& experiment, const SimulatedBand& band, const MisfitOptions& options) {
  MisfitFeatures out;
  const std::size_t n = band.size();
  const int k = band.n_replicates();
  out.k = k;
  if (n == 0) return out;
  const double sigma_c = experiment.confining_pressure_Pa;
  std::vector<double> meas_q(n), meas_v;
  for (std::size_t i = 0; i < n; ++i) meas_q[i] = experiment.curve.axial_stress_Pa[band.grid_index[i]] - sigma_c;
  const bool vol = options.use_volumetric_strain && experiment.curve.has_volumetric_strain() && band.has_volumetric_strain();
  if (vol)
    for (std::size_t i = 0; i < n; ++i) meas_v.push_back(experiment.curve.volumetric_strain[band.grid_index[i]]);

  const std::vector<Bin> bins = make_bins(band.axial_strain, options.bin_edges);
  struct Feature {
    bool stress;
    const Bin* bin;
  };
  std::vector<Feature> features;
  for (const auto& b : bins) features.push_back({true, &b});
  if (vol)
    for (const auto& b : bins) features.push_back({false, &b});
  const auto nf = static_cast<Eigen::Index>(features.size());
  // One feature per measured cycle that every replicate performed: its unload-reload modulus.
  struct CycleFeature {
    std::size_t index;
    CycleMatch match;
    double measured;
    std::vector<double> replicate;
    double measurement_var;
  };
  std::vector<CycleFeature> cycles;
  if (options.use_unload_reload)
    for (std::size_t c = 0; c < experiment.curve.cycles.size(); ++c) {
      CycleFeature f{c, match_cycle(experiment, band, c), 0.0, {}, 0.0};
      const auto measured = unload_reload_modulus(f.match.strain, f.match.measured_q);
      if (!measured || k < 1) continue;
      f.measured = *measured;
      bool all = true;
      for (const auto& q : f.match.replicate_q) {
        const auto v = unload_reload_modulus(f.match.strain, q);
        if (!v) all = false;
        else f.replicate.push_back(*v);
      }
      if (!all) continue;
      // Variance of a least-squares slope under independent reading noise: sigma^2 / Sxx.
      const double sigma = experiment.stress_uncertainty_Pa;
      double mx = 0.0, sxx = 0.0;
      for (double x : f.match.strain) mx += x / static_cast<double>(f.match.strain.size());
      for (double x : f.match.strain) sxx += (x - mx) * (x - mx);
      f.measurement_var = sxx > 0.0 ? sigma * sigma / sxx : 0.0;
      cycles.push_back(std::move(f));
    }
  const auto nc = static_cast<Eigen::Index>(cycles.size());

  out.samples.resize(k, nf + nc);
  out.residual.resize(nf + nc);
  out.scale.resize(nf + nc);
  out.measurement_var.resize(nf + nc);
  out.floor_var.resize(nf + nc);
  const double stress_scale = std::max(rms(meas_q), 1e-12 * sigma_c);
  const double vol_scale = vol ? std::max(rms(meas_v), 1e-4) : 1.0;
  double sim_rms[2] = {0.0, 0.0};
  int sim_count[2] = {0, 0};
  for (Eigen::Index f = 0; f < nf; ++f) {
    const auto& [stress, bin] = features[static_cast<std::size_t>(f)];
    for (int r = 0; r < k; ++r) {
      const Curve& c = band.replicates[static_cast<std::size_t>(r)];
      out.samples(r, f) = stress ? bin_mean(c.axial_stress_Pa, *bin) - sigma_c : bin_mean(c.volumetric_strain, *bin);
    }
    const double measured = bin_mean(stress ? meas_q : meas_v, *bin);
    const double simulated = out.samples.col(f).mean();
    out.residual(f) = simulated - measured;
    const double sigma = stress ? experiment.stress_uncertainty_Pa : experiment.volumetric_strain_uncertainty;
    out.measurement_var(f) = sigma * sigma / static_cast<double>(bin->points.size());
    const double fl = options.variance_floor_rel * (stress ? stress_scale : vol_scale);
    out.floor_var(f) = fl * fl;
    sim_rms[stress ? 0 : 1] += simulated * simulated;
    ++sim_count[stress ? 0 : 1];
    out.keys.push_back((stress ? "stress:" : "volumetric_strain:") + to_message(bin->lower) + ":" + to_message(bin->upper));
    MisfitBin mb;
    mb.observable = stress ? "stress" : "volumetric_strain";
    mb.lower = bin->lower;
    mb.upper = bin->upper;
    mb.n_points = static_cast<int>(bin->points.size());
    mb.strain_mean = bin_mean(band.axial_strain, *bin);
    mb.measured = measured;
    mb.simulated = simulated;
    mb.residual = out.residual(f);
    out.bins.push_back(mb);
  }
  // Each feature's scatter is pooled across experiments relative to a magnitude. Stress
  // (positive, scatter roughly proportional to it): hypot(the bin's simulated mean
  // deviator, a fraction of the experiment's RMS). Volumetric strain crosses zero, so its
  // scatter is not proportional to the local value: the experiment's RMS (at least 1e-4).
  const double stress_rms = std::sqrt(sim_rms[0] / std::max(sim_count[0], 1));
  const double vol_rms = std::max(std::sqrt(sim_rms[1] / std::max(sim_count[1], 1)), 1e-4);
  for (Eigen::Index f = 0; f < nf; ++f) {
    out.scale(f) = features[static_cast<std::size_t>(f)].stress
                       ? std::max(std::hypot(out.samples.col(f).mean(), options.pooling_scale_floor * stress_rms), 1e-300)
                       : vol_rms;
  }
  // Cycle features: pooled relative to the simulated modulus (positive, scatter roughly
  // proportional to it).
  for (Eigen::Index c = 0; c < nc; ++c) {
    const CycleFeature& cf = cycles[static_cast<std::size_t>(c)];
    const Eigen::Index f = nf + c;
    for (int r = 0; r < k; ++r) out.samples(r, f) = cf.replicate[static_cast<std::size_t>(r)];
    const double simulated = out.samples.col(f).mean();
    out.residual(f) = simulated - cf.measured;
    out.measurement_var(f) = cf.measurement_var;
    const double fl = options.variance_floor_rel * std::fabs(cf.measured);
    out.floor_var(f) = std::max(fl * fl, 1e-300);
    out.scale(f) = std::max(std::fabs(simulated), 1e-300);
    out.keys.push_back("unload_reload_modulus:" + std::to_string(cf.index));
    const UnloadReloadCycle& mc = experiment.curve.cycles[cf.index];
    MisfitBin mb;
    mb.observable = "unload_reload_modulus";
    mb.lower = mb.upper = mb.strain_mean = mc.reversal_strain;
    mb.n_points = static_cast<int>(cf.match.strain.size());
    mb.measured = cf.measured;
    mb.simulated = simulated;
    mb.residual = out.residual(f);
    out.bins.push_back(mb);
  }
  return out;
}

// Standardised deviations of one experiment's replicates (K x m), centred on their mean.
Eigen::MatrixXd standardised_deviations(const MisfitFeatures& x) {
  if (x.k < 1) return Eigen::MatrixXd(0, x.scale.size());
  const Eigen::RowVectorXd mean = x.samples.colwise().mean();
  Eigen::MatrixXd z = x.samples.rowwise() - mean;
  for (Eigen::Index f = 0; f < z.cols(); ++f) z.col(f) /= x.scale(f);
  return z;
}

// The chi2, likelihood and noise budget of one experiment's features under a noise model.
Misfit finish_misfit(const MisfitFeatures& x, const ExperimentNoise& noise, const MisfitOptions& options) {
  Misfit m;
  m.bins = x.bins;
  const auto nf = x.residual.size();
  if (nf == 0) return m;
  const Eigen::MatrixXd& s = noise.replicate_covariance;
  const double c = options.measured_sample_variance_factor;
  const int k = std::max(noise.n_replicates, 1);
  const Eigen::MatrixXd sigma = misfit_covariance(noise, options);

  const Eigen::LDLT<Eigen::MatrixXd> ldlt(sigma);
  m.chi2 = x.residual.dot(ldlt.solve(x.residual));
  double log_det = 0.0;
  for (Eigen::Index i = 0; i < nf; ++i) log_det += std::log(ldlt.vectorD()(i));
  m.n_bins = static_cast<int>(nf);
  m.neg2_log_likelihood = m.chi2 + log_det + static_cast<double>(nf) * std::log(2.0 * std::numbers::pi);
  m.p_value = chi_square_survival(m.chi2, static_cast<double>(nf));
  m.shrinkage = noise.shrinkage;
  m.noise_known = noise.known;

  NoiseBudget budget;
  for (Eigen::Index f = 0; f < nf; ++f) {
    auto& mb = m.bins[static_cast<std::size_t>(f)];
    mb.variance_simulation_seeds = s(f, f) / k;
    mb.variance_measured_sample = c * s(f, f);
    mb.variance_measurement = noise.measurement_variance(f);
    mb.sd = std::sqrt(sigma(f, f));
    mb.z = mb.residual / mb.sd;
    const double total = mb.variance_simulation_seeds + mb.variance_measured_sample + mb.variance_measurement;
    if (total > 0.0) {
      budget.simulation_seeds += mb.variance_simulation_seeds / total;
      budget.measured_sample += mb.variance_measured_sample / total;
      budget.measurement += mb.variance_measurement / total;
    }
  }
  const double sum = budget.simulation_seeds + budget.measured_sample + budget.measurement;
  if (sum > 0.0) {
    budget.simulation_seeds /= sum;
    budget.measured_sample /= sum;
    budget.measurement /= sum;
  }
  m.noise = budget;
  return m;
}

// The inverse of a covariance estimated with dof degrees of freedom is biased high
// (Wishart: E[S^-1] = dof / (dof - m - 1) Sigma^-1); the covariance is inflated by that
// factor, with the dimension m reduced by the shrinkage towards the diagonal to
// m_eff = 1 + (1 - lambda)(m - 1), and capped at dof / 2 when dof - m_eff - 1 < 2.
double estimated_covariance_inflation(double dof, double m, double lambda) {
  if (!(dof >= 1.0)) return 1.0;
  const double m_eff = 1.0 + (1.0 - lambda) * (m - 1.0);
  const double denominator = dof - m_eff - 1.0;
  return denominator >= 2.0 ? dof / denominator : std::max(1.0, dof / 2.0);
}

// The noise of a group of experiments whose seed covariance is estimated together.
std::vector<ExperimentNoise> group_noise(const std::vector<const MisfitFeatures*>& group,
                                         const std::vector<std::string>& ids, const MisfitOptions& options) {
  if (group.empty()) return {};
  const auto m = group.front()->scale.size();
  Eigen::Index rows = 0;
  double dof = 0.0;
  for (const auto* x : group)
    if (x->k >= 2) rows += x->k, dof += x->k - 1;
  Eigen::MatrixXd pooled(rows, m);
  Eigen::Index at = 0;
  for (const auto* x : group)
    if (x->k >= 2) {
      pooled.middleRows(at, x->k) = standardised_deviations(*x);
      at += x->k;
    }
  double lambda = 1.0;
  Eigen::MatrixXd cov = shrunk_covariance_of_centered(pooled, dof, options.correlation_shrinkage, &lambda);
  double inflation = 1.0;
  if (options.correct_estimated_covariance) inflation = estimated_covariance_inflation(dof, static_cast<double>(m), lambda);
  cov *= inflation;
  std::vector<ExperimentNoise> out;
  for (std::size_t g = 0; g < group.size(); ++g) {
    const auto* x = group[g];
    ExperimentNoise n;
    n.id = ids[g];
    n.keys = x->keys;
    n.replicate_covariance = x->scale.asDiagonal() * cov * x->scale.asDiagonal();
    n.measurement_variance = x->measurement_var;
    n.floor_variance = x->floor_var;
    n.n_replicates = x->k;
    n.shrinkage = lambda;
    n.inflation = inflation;
    n.degrees_of_freedom = dof;
    n.known = dof >= 1.0 && x->k >= 1;
    out.push_back(std::move(n));
  }
  return out;
}

}  // namespace

FeatureSamples feature_samples(const Experiment& experiment, const SimulatedBand& band, const MisfitOptions& options) {
  const MisfitFeatures x = misfit_features(experiment, band, options);
  FeatureSamples out;
  out.keys = x.keys;
  out.samples = x.samples;
  out.scale = x.scale;
  out.measured.resize(static_cast<Eigen::Index>(x.bins.size()));
  for (std::size_t f = 0; f < x.bins.size(); ++f) out.measured(static_cast<Eigen::Index>(f)) = x.bins[f].measured;
  return out;
}

Eigen::MatrixXd misfit_covariance(const ExperimentNoise& noise, const MisfitOptions& options) {
  const int k = std::max(noise.n_replicates, 1);
  Eigen::MatrixXd sigma = (1.0 / k + options.measured_sample_variance_factor) * noise.replicate_covariance;
  sigma.diagonal() += noise.measurement_variance + noise.floor_variance;
  return sigma;
}

const ExperimentNoise* NoiseModel::find(const std::string& id) const {
  for (const auto& e : experiments)
    if (e.id == id) return &e;
  return nullptr;
}

Misfit experiment_misfit(const Experiment& experiment, const SimulatedBand& band, const MisfitOptions& options) {
  const MisfitFeatures x = misfit_features(experiment, band, options);
  return finish_misfit(x, group_noise({&x}, {experiment.id}, options).front(), options);
}

std::vector<Misfit> dataset_misfits(const Dataset& dataset, const std::vector<SimulatedBand>& bands,
                                    const MisfitOptions& options, const NoiseModel* reference, NoiseModel* used) {
  if (bands.size() != dataset.experiments.size())
    throw InputError("dataset_misfits.bands", "needs one band per experiment (" +
                                                  std::to_string(dataset.experiments.size()) + ")",
                     std::to_string(bands.size()));
  std::vector<MisfitFeatures> features;
  for (std::size_t i = 0; i < bands.size(); ++i) features.push_back(misfit_features(dataset.experiments[i], bands[i], options));
  NoiseModel model;
  model.experiments.resize(bands.size());
  if (reference) {
    for (std::size_t i = 0; i < bands.size(); ++i) {
      const std::string& id = dataset.experiments[i].id;
      const ExperimentNoise* n = reference->find(id);
      if (!n) throw InputError("experiment " + id, "must be in the reference noise model", "not there");
      if (n->keys != features[i].keys)
        throw InputError("experiment " + id, "must be compared on the reference noise model's misfit bins (" +
                                                 std::to_string(n->keys.size()) + ")",
                         std::to_string(features[i].keys.size()) + " bins (the simulated strain range differs?)");
      model.experiments[i] = *n;
    }
  } else {
    std::vector<bool> done(bands.size(), false);
    for (std::size_t i = 0; i < bands.size(); ++i) {
      if (done[i]) continue;
      std::vector<std::size_t> members = {i};
      if (options.pool_across_experiments)
        for (std::size_t j = i + 1; j < bands.size(); ++j)
          if (!done[j] && features[j].keys == features[i].keys) members.push_back(j);
      std::vector<const MisfitFeatures*> group;
      std::vector<std::string> ids;
      for (auto j : members) group.push_back(&features[j]), ids.push_back(dataset.experiments[j].id), done[j] = true;
      std::vector<ExperimentNoise> noise = group_noise(group, ids, options);
      for (std::size_t g = 0; g < members.size(); ++g) model.experiments[members[g]] = std::move(noise[g]);
    }
  }
  std::vector<Misfit> out;
  for (std::size_t i = 0; i < bands.size(); ++i) out.push_back(finish_misfit(features[i], model.experiments[i], options));
  if (used) *used = std::move(model);
  return out;
}

ExperimentComparison compare_experiment(const Experiment& experiment, const SimulatedBand& band,
                                        const ComparisonOptions& options) {
  options.validate();
  ExperimentComparison out;
  out.id = experiment.id;
  out.confining_pressure_Pa = experiment.confining_pressure_Pa;
  out.n_replicates = band.n_replicates();
  out.n_points_measured = static_cast<int>(experiment.curve.size());
  out.n_points_compared = static_cast<int>(band.size());
  if (band.size() == 0) {
    const std::string range = band.replicates.empty() ? "nothing"
                                                      : "strains outside the measured " +
                                                            to_message(experiment.curve.axial_strain.front()) + " .. " +
                                                            to_message(experiment.curve.axial_strain.back());
    throw InputError("experiment " + experiment.id, "needs simulated curves covering some measured strains", range);
  }
  const std::size_t n = band.size();
  const double sigma_c = experiment.confining_pressure_Pa;
  const double sample_factor = options.misfit.measured_sample_variance_factor;
  out.strain_min_compared = band.axial_strain.front();
  out.strain_max_compared = band.axial_strain.back();

  std::vector<double> meas_q(n), sim_q(n), res(n);
  for (std::size_t i = 0; i < n; ++i) {
    meas_q[i] = experiment.curve.axial_stress_Pa[band.grid_index[i]] - sigma_c;
    sim_q[i] = band.stress_mean_Pa[i] - sigma_c;
    res[i] = sim_q[i] - meas_q[i];
  }
  out.deviator_rms_Pa = rms(meas_q);
  if (!(out.deviator_rms_Pa > 0.0))
    throw InputError("experiment " + experiment.id,
                     "needs a non-zero measured deviator stress (is axial_stress_Pa the total axial stress?)",
                     "sigma_a = sigma_c at every compared point");
  out.stress_rmse_Pa = rms(res);
  out.stress_rmse_rel = out.stress_rmse_Pa / out.deviator_rms_Pa;
  out.stress_bias_rel = mean(res) / out.deviator_rms_Pa;

  const bool vol = experiment.curve.has_volumetric_strain() && band.has_volumetric_strain();
  std::vector<double> vres;
  if (vol) {
    for (std::size_t i = 0; i < n; ++i)
      vres.push_back(band.volumetric_mean[i] - experiment.curve.volumetric_strain[band.grid_index[i]]);
    out.volumetric_rmse = rms(vres);
    out.volumetric_bias = mean(vres);
  }

  for (const auto& w : options.windows) {
    WindowMetrics wm;
    wm.window = w;
    std::vector<double> r, q, v;
    for (std::size_t i = 0; i < n; ++i)
      if (w.contains(band.axial_strain[i])) {
        r.push_back(res[i]);
        q.push_back(meas_q[i]);
        if (vol) v.push_back(vres[i]);
      }
    wm.n_points = static_cast<int>(r.size());
    if (!r.empty()) {
      wm.stress_rmse_Pa = rms(r);
      const double scale = rms(q);
      if (scale > 0.0) {
        wm.stress_rmse_rel = *wm.stress_rmse_Pa / scale;
        wm.stress_bias_rel = mean(r) / scale;
      }
      if (vol) {
        wm.volumetric_rmse = rms(v);
        wm.volumetric_bias = mean(v);
      }
    }
    out.windows.push_back(wm);
  }

  // Modulus and peak: the same estimator on the measured points and on every replicate at
  // the same strains.
  const auto& strain = band.axial_strain;
  auto modulus_of = [&](const std::vector<double>& q) { return options.modulus(strain, q); };
  auto peak_of = [](const std::vector<double>& q) -> std::optional<double> {
    return q.empty() ? std::nullopt : std::optional<double>(*std::max_element(q.begin(), q.end()));
  };
  std::vector<double> rep_modulus, rep_peak;
  for (const auto& r : band.replicates) {
    const auto q = deviator_stress(r, sigma_c);
    if (auto e = modulus_of(q)) rep_modulus.push_back(*e);
    rep_peak.push_back(*peak_of(q));
  }
  const double sigma_meas = experiment.stress_uncertainty_Pa;
  out.modulus = compare_scalar(modulus_of(meas_q), rep_modulus,
                               noise_sd(meas_q, sigma_meas, options.noise_draws, modulus_of), sample_factor);
  out.peak = compare_scalar(peak_of(meas_q), rep_peak, noise_sd(meas_q, sigma_meas, options.noise_draws, peak_of),
                            sample_factor);
  out.peak_at_end = std::max_element(meas_q.begin(), meas_q.end()) == meas_q.end() - 1;

  out.packing = compare_packing(experiment, band, sample_factor, options.packing_z_threshold);
  for (std::size_t k = 0; k < experiment.curve.cycles.size(); ++k) {
    const UnloadReloadCycle& mc = experiment.curve.cycles[k];
    CycleComparison cc;
    cc.index = static_cast<int>(k);
    cc.reversal_strain = mc.reversal_strain;
    cc.amplitude = mc.amplitude();
    const CycleMatch m = match_cycle(experiment, band, k);
    cc.n_points_measured = m.n_measured;
    cc.n_points_compared = static_cast<int>(m.strain.size());
    cc.note = m.note;
    if (cc.note.empty() && cc.n_points_compared < options.min_cycle_points)
      cc.note = std::to_string(cc.n_points_compared) + " of " + std::to_string(cc.n_points_measured) +
                " measured points lie on every simulated cycle, need " + std::to_string(options.min_cycle_points);
    if (cc.note.empty()) {
      std::vector<double> values;
      for (const auto& q : m.replicate_q)
        if (auto v = unload_reload_modulus(m.strain, q)) values.push_back(*v);
      auto estimate = [&](const std::vector<double>& q) { return unload_reload_modulus(m.strain, q); };
      cc.modulus = compare_scalar(estimate(m.measured_q), values,
                                  noise_sd(m.measured_q, sigma_meas, options.noise_draws, estimate), sample_factor);
      if (!cc.modulus.rel_error) cc.note = "no unload-reload modulus (too few points or no strain spread)";
    }
    out.cycles.push_back(std::move(cc));
  }

  out.misfit = experiment_misfit(experiment, band, options.misfit);
  return out;
}

Misfit combine_misfits(const std::vector<ExperimentComparison>& experiments) {
  Misfit m;
  m.noise_known = !experiments.empty();
  double shrink = 0.0;
  for (const auto& e : experiments) {
    m.chi2 += e.misfit.chi2;
    m.neg2_log_likelihood += e.misfit.neg2_log_likelihood;
    m.n_bins += e.misfit.n_bins;
    m.noise_known = m.noise_known && e.misfit.noise_known;
    shrink += e.misfit.shrinkage;
    const double w = e.misfit.n_bins;
    m.noise.simulation_seeds += w * e.misfit.noise.simulation_seeds;
    m.noise.measured_sample += w * e.misfit.noise.measured_sample;
    m.noise.measurement += w * e.misfit.noise.measurement;
  }
  if (!experiments.empty()) m.shrinkage = shrink / static_cast<double>(experiments.size());
  const double sum = m.noise.simulation_seeds + m.noise.measured_sample + m.noise.measurement;
  if (sum > 0.0) {
    m.noise.simulation_seeds /= sum;
    m.noise.measured_sample /= sum;
    m.noise.measurement /= sum;
  }
  m.p_value = m.n_bins > 0 ? chi_square_survival(m.chi2, m.n_bins) : 1.0;
  return m;
}

DatasetComparison compare_dataset(const Dataset& dataset, const std::vector<SimulatedBand>& bands,
                                  const ComparisonOptions& options, const NoiseModel* reference_noise) {
  if (bands.size() != dataset.experiments.size())
    throw InputError("compare_dataset.bands", "needs one band per experiment (" +
                                                  std::to_string(dataset.experiments.size()) + ")",
                     std::to_string(bands.size()));
  DatasetComparison out;
  double sum = 0.0;
  for (std::size_t i = 0; i < bands.size(); ++i) {
    out.experiments.push_back(compare_experiment(dataset.experiments[i], bands[i], options));
    sum += out.experiments.back().stress_rmse_rel * out.experiments.back().stress_rmse_rel;
  }
  if (!bands.empty()) out.stress_rmse_rel = std::sqrt(sum / static_cast<double>(bands.size()));
  const double c = options.misfit.measured_sample_variance_factor;
  if (options.misfit.pool_across_experiments) {
    pool_scalar_noise(out.experiments, &ExperimentComparison::modulus, c);
    pool_scalar_noise(out.experiments, &ExperimentComparison::peak, c);
    std::vector<ScalarComparison*> cycles;
    for (auto& e : out.experiments)
      for (auto& cc : e.cycles)
        if (cc.compared()) cycles.push_back(&cc.modulus);
    pool_scalar_noise(cycles, c);
    // The packing fraction's scatter is pooled in absolute terms (it is similar for every
    // shape and pressure, a few thousandths at 300 clumps).
    double sum = 0.0, dof = 0.0;
    for (const auto& e : out.experiments)
      if (e.packing.simulated.n >= 2) sum += (e.packing.simulated.n - 1) * e.packing.simulated.sd * e.packing.simulated.sd,
                                      dof += e.packing.simulated.n - 1;
    if (dof > 0.0)
      for (auto& e : out.experiments) {
        if (e.packing.simulated.n == 0) continue;
        e.packing.pooled_sd = std::sqrt(sum / dof);
        set_packing_noise(e.packing, *e.packing.pooled_sd, c, options.packing_z_threshold);
      }
  }
  {
    double sum = 0.0;
    int n = 0;
    for (const auto& e : out.experiments)
      for (const auto& cc : e.cycles)
        if (cc.compared()) sum += *cc.modulus.rel_error * *cc.modulus.rel_error, ++n;
    if (n > 0) out.unload_reload_rel_error_rms = std::sqrt(sum / n);
  }
  out.preparation = check_preparation(dataset, out.experiments, options.packing_z_threshold);
  const std::vector<Misfit> misfits = dataset_misfits(dataset, bands, options.misfit, reference_noise, &out.noise);
  for (std::size_t i = 0; i < misfits.size(); ++i) out.experiments[i].misfit = misfits[i];
  out.misfit = combine_misfits(out.experiments);
  return out;
}

PreparationCheck check_preparation(const Dataset& dataset, const std::vector<ExperimentComparison>& experiments,
                                   double z_threshold) {
  PreparationCheck check;
  const ExperimentComparison* worst = nullptr;
  for (const auto& e : experiments) {
    if (!e.packing.z) continue;
    ++check.n_measured;
    check.chi2 += *e.packing.z * *e.packing.z;
    if (std::fabs(*e.packing.z) > z_threshold) ++check.n_differ;
    if (!worst || std::fabs(*e.packing.z) > std::fabs(*worst->packing.z)) worst = &e;
  }
  if (check.n_measured == 0) return check;
  check.p_value = chi_square_survival(check.chi2, check.n_measured);
  check.differs = check.n_differ > 0;
  auto f3 = [](double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.3f", v);
    return std::string(buf);
  };
  auto g = [](double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.2g", v);
    return std::string(buf);
  };
  auto where = [&](const ExperimentComparison& e) {
    std::string shape = e.id;
    for (const auto& x : dataset.experiments)
      if (x.id == e.id) shape = shape_words(x.shape);
    char buf[64];
    std::snprintf(buf, sizeof buf, " at %.3g kPa", e.confining_pressure_Pa / 1e3);
    return shape + buf;
  };
  const PackingComparison& w = worst->packing;
  const std::string numbers = "measured phi " + f3(*w.measured) + " +- " + f3(w.measured_uncertainty) + ", simulated " +
                              f3(w.simulated.mean) + " +- " + f3(w.pooled_sd.value_or(w.simulated.sd)) + " (" +
                              where(*worst) + ", " + worst->id + ", z = " + g(*w.z) + ")";
  if (check.differs) {
    check.statement = "the sample preparation differs: " + numbers;
    if (check.n_differ > 1)
      check.statement += "; " + std::to_string(check.n_differ) + " of " + std::to_string(check.n_measured) +
                         " experiments differ beyond " + g(z_threshold) + " sigma";
    check.statement += ". Match it (the model's preparation.target_packing_fraction, or compare --match-packing) "
                       "before reading the errors below: a denser or looser packing changes stiffness, strength and "
                       "dilation as much as a missing physical effect would";
  } else {
    check.statement = "the initial packing fraction matches the measurement in " +
                      (check.n_measured == 1 ? std::string("the experiment") : "all " + std::to_string(check.n_measured) + " experiments") +
                      " within " + g(z_threshold) + " sigma (largest difference: " + numbers + ")";
  }
  return check;
}

std::vector<PackingShift> packing_shift(const DatasetComparison& a, const DatasetComparison& b) {
  std::vector<PackingShift> out;
  for (const auto& ea : a.experiments)
    for (const auto& eb : b.experiments) {
      if (ea.id != eb.id || ea.packing.simulated.n == 0 || eb.packing.simulated.n == 0) continue;
      PackingShift s;
      s.id = ea.id;
      s.shift = eb.packing.simulated.mean - ea.packing.simulated.mean;
      const double sa = ea.packing.pooled_sd.value_or(ea.packing.simulated.sd);
      const double sb = eb.packing.pooled_sd.value_or(eb.packing.simulated.sd);
      s.se = std::sqrt(sa * sa / ea.packing.simulated.n + sb * sb / eb.packing.simulated.n);
      s.z = s.se > 0.0 ? s.shift / s.se : 0.0;
      out.push_back(s);
    }
  return out;
}

const ExperimentComparison& DatasetComparison::experiment(const std::string& id) const {
  for (const auto& e : experiments)
    if (e.id == id) return e;
  throw InputError("experiment id", "must name a compared experiment", "'" + id + "'");
}

json to_json(const WindowMetrics& w) {
  return {{"window", w.window.name},          {"strain_lower", w.window.lower},
          {"strain_upper", w.window.upper},   {"n_points", w.n_points},
          {"stress_rmse_Pa", opt(w.stress_rmse_Pa)}, {"stress_rmse_rel", opt(w.stress_rmse_rel)},
          {"stress_bias_rel", opt(w.stress_bias_rel)}, {"volumetric_rmse", opt(w.volumetric_rmse)},
          {"volumetric_bias", opt(w.volumetric_bias)}};
}

json to_json(const ScalarComparison& s) {
  return {{"measured", opt(s.measured)},
          {"simulated_mean", s.simulated.n ? json(s.simulated.mean) : json(nullptr)},
          {"simulated_sd", s.simulated.n >= 2 ? json(s.simulated.sd) : json(nullptr)},
          {"simulated_n", s.simulated.n},
          {"pooled_sd", opt(s.pooled_sd)},
          {"measurement_sd", s.measurement_sd},
          {"rel_error", opt(s.rel_error)},
          {"noise_sd", opt(s.noise_sd)},
          {"z", opt(s.z)}};
}

json to_json(const Misfit& m) {
  json bins = json::array();
  auto edge = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  for (const auto& b : m.bins)
    bins.push_back({{"observable", b.observable},
                    {"strain_lower", edge(b.lower)},
                    {"strain_upper", edge(b.upper)},
                    {"n_points", b.n_points},
                    {"strain_mean", b.strain_mean},
                    {"measured", b.measured},
                    {"simulated", b.simulated},
                    {"residual", b.residual},
                    {"sd", b.sd},
                    {"z", b.z},
                    {"variance_simulation_seeds", b.variance_simulation_seeds},
                    {"variance_measured_sample", b.variance_measured_sample},
                    {"variance_measurement", b.variance_measurement}});
  json j = {{"chi2", m.chi2},
            {"neg2_log_likelihood", m.neg2_log_likelihood},
            {"n_bins", m.n_bins},
            {"p_value", m.p_value},
            {"correlation_shrinkage", m.shrinkage},
            {"noise_known", m.noise_known},
            {"noise_budget",
             {{"simulation_seeds", m.noise.simulation_seeds},
              {"measured_sample", m.noise.measured_sample},
              {"measurement", m.noise.measurement}}}};
  if (!m.bins.empty()) j["bins"] = bins;
  return j;
}

json to_json(const PackingComparison& p) {
  return {{"measured", opt(p.measured)},
          {"measured_uncertainty", p.measured ? json(p.measured_uncertainty) : json(nullptr)},
          {"simulated_mean", p.simulated.n ? json(p.simulated.mean) : json(nullptr)},
          {"simulated_sd", p.simulated.n >= 2 ? json(p.simulated.sd) : json(nullptr)},
          {"simulated_n", p.simulated.n},
          {"pooled_sd", opt(p.pooled_sd)},
          {"difference", opt(p.difference)},
          {"noise_sd", opt(p.noise_sd)},
          {"z", opt(p.z)},
          {"differs", p.differs}};
}

json to_json(const CycleComparison& c) {
  return {{"index", c.index},
          {"reversal_strain", c.reversal_strain},
          {"amplitude", c.amplitude},
          {"n_points_measured", c.n_points_measured},
          {"n_points_compared", c.n_points_compared},
          {"modulus_rel_error", opt(c.modulus.rel_error)},
          {"modulus", to_json(c.modulus)},
          {"note", c.note}};
}

json to_json(const PreparationCheck& c) {
  return {{"n_measured", c.n_measured}, {"n_differ", c.n_differ}, {"chi2", c.chi2},
          {"p_value", c.p_value},       {"differs", c.differs},   {"statement", c.statement}};
}

json to_json(const ExperimentComparison& c) {
  json windows = json::array();
  for (const auto& w : c.windows) windows.push_back(to_json(w));
  json cycles = json::array();
  for (const auto& x : c.cycles) cycles.push_back(to_json(x));
  return {{"id", c.id},
          {"confining_pressure_Pa", c.confining_pressure_Pa},
          {"n_replicates", c.n_replicates},
          {"n_points_measured", c.n_points_measured},
          {"n_points_compared", c.n_points_compared},
          {"strain_min_compared", c.strain_min_compared},
          {"strain_max_compared", c.strain_max_compared},
          {"deviator_rms_Pa", c.deviator_rms_Pa},
          {"stress_rmse_Pa", c.stress_rmse_Pa},
          {"stress_rmse_rel", c.stress_rmse_rel},
          {"stress_bias_rel", c.stress_bias_rel},
          {"modulus_rel_error", opt(c.modulus.rel_error)},
          {"modulus", to_json(c.modulus)},
          {"peak_rel_error", opt(c.peak.rel_error)},
          {"peak", to_json(c.peak)},
          {"peak_at_end", c.peak_at_end},
          {"volumetric_rmse", opt(c.volumetric_rmse)},
          {"volumetric_bias", opt(c.volumetric_bias)},
          {"windows", windows},
          {"initial_packing_fraction", to_json(c.packing)},
          {"unload_reload", cycles},
          {"misfit", to_json(c.misfit)}};
}

json to_json(const DatasetComparison& c) {
  json experiments = json::array();
  for (const auto& e : c.experiments) experiments.push_back(to_json(e));
  json j = {{"stress_rmse_rel", c.stress_rmse_rel}};
  j["preparation"] = to_json(c.preparation);
  j["unload_reload_rel_error_rms"] = opt(c.unload_reload_rel_error_rms);
  j["misfit"] = to_json(c.misfit);
  j["experiments"] = experiments;
  return j;
}

}  // namespace granevo::calibration
