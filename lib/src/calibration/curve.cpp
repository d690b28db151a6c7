#include "granevo/calibration/curve.hpp"

#include <algorithm>
#include <cmath>

#include "granevo/calibration/stats.hpp"
#include "granevo/error.hpp"

namespace granevo::calibration {

void validate_curve(const Curve& curve, const std::string& where) {
  const std::size_t n = curve.axial_strain.size();
  if (curve.axial_stress_Pa.size() != n)
    throw InputError(where + ".axial_stress_Pa", "must have one value per strain (" + std::to_string(n) + ")",
                     std::to_string(curve.axial_stress_Pa.size()));
  if (!curve.volumetric_strain.empty() && curve.volumetric_strain.size() != n)
    throw InputError(where + ".volumetric_strain", "must be empty or have one value per strain (" +
                                                       std::to_string(n) + ")",
                     std::to_string(curve.volumetric_strain.size()));
  for (std::size_t i = 0; i < n; ++i) {
    std::string at(1, '[');
    at += std::to_string(i);
    at += ']';
    if (!std::isfinite(curve.axial_strain[i]))
      throw InputError(where + ".axial_strain" + at, "must be finite", to_message(curve.axial_strain[i]));
    if (!std::isfinite(curve.axial_stress_Pa[i]))
      throw InputError(where + ".axial_stress_Pa" + at, "must be finite", to_message(curve.axial_stress_Pa[i]));
    if (!curve.volumetric_strain.empty() && !std::isfinite(curve.volumetric_strain[i]))
      throw InputError(where + ".volumetric_strain" + at, "must be finite", to_message(curve.volumetric_strain[i]));
    if (i > 0 && !(curve.axial_strain[i] > curve.axial_strain[i - 1]))
      throw InputError(where + ".axial_strain" + at,
                       "must increase strictly (previous " + to_message(curve.axial_strain[i - 1]) + ")",
                       to_message(curve.axial_strain[i]));
  }
  for (std::size_t k = 0; k < curve.cycles.size(); ++k) {
    const UnloadReloadCycle& c = curve.cycles[k];
    const std::string at = where + ".cycles[" + std::to_string(k) + "]";
    if (!std::isfinite(c.reversal_strain) || !std::isfinite(c.reversal_stress_Pa))
      throw InputError(at + ".reversal", "must be finite", to_message(c.reversal_strain) + ", " + to_message(c.reversal_stress_Pa));
    if (n == 0 || c.reversal_strain < curve.axial_strain.front() || c.reversal_strain > curve.axial_strain.back())
      throw InputError(at + ".reversal_strain", "must lie on the loading envelope",
                       to_message(c.reversal_strain));
    if (k > 0 && !(c.reversal_strain > curve.cycles[k - 1].reversal_strain))
      throw InputError(at + ".reversal_strain",
                       "must be above the previous cycle's (" + to_message(curve.cycles[k - 1].reversal_strain) + ")",
                       to_message(c.reversal_strain));
    auto check_branch = [&](const CurveBranch& b, const std::string& name, bool decreasing) {
      const std::size_t m = b.axial_strain.size();
      if (b.axial_stress_Pa.size() != m || (!b.volumetric_strain.empty() && b.volumetric_strain.size() != m))
        throw InputError(at + "." + name, "must have one stress (and volumetric strain) per strain", std::to_string(m));
      for (std::size_t i = 0; i < m; ++i) {
        if (!std::isfinite(b.axial_strain[i]) || !std::isfinite(b.axial_stress_Pa[i]) ||
            (!b.volumetric_strain.empty() && !std::isfinite(b.volumetric_strain[i])))
          throw InputError(at + "." + name + "[" + std::to_string(i) + "]", "must be finite", to_message(b.axial_strain[i]));
        if (i > 0 && (decreasing ? !(b.axial_strain[i] < b.axial_strain[i - 1]) : !(b.axial_strain[i] > b.axial_strain[i - 1])))
          throw InputError(at + "." + name + ".axial_strain[" + std::to_string(i) + "]",
                           std::string("must ") + (decreasing ? "decrease" : "increase") + " strictly (previous " +
                               to_message(b.axial_strain[i - 1]) + ")",
                           to_message(b.axial_strain[i]));
      }
    };
    check_branch(c.unloading, "unloading", true);
    check_branch(c.reloading, "reloading", false);
    if (c.unloading.empty()) throw InputError(at + ".unloading", "needs at least one point", "none");
    if (!(c.unloading.axial_strain.front() < c.reversal_strain))
      throw InputError(at + ".unloading.axial_strain[0]", "must be below the reversal strain " + to_message(c.reversal_strain),
                       to_message(c.unloading.axial_strain.front()));
    if (!c.reloading.empty()) {
      if (!(c.reloading.axial_strain.front() > c.lowest_strain()))
        throw InputError(at + ".reloading.axial_strain[0]", "must be above the unloading's lowest strain " + to_message(c.lowest_strain()),
                         to_message(c.reloading.axial_strain.front()));
      if (c.reloading.axial_strain.back() > c.reversal_strain)
        throw InputError(at + ".reloading.axial_strain", "must end at or below the reversal strain " + to_message(c.reversal_strain) +
                                                             " (points beyond it belong to the loading envelope)",
                         to_message(c.reloading.axial_strain.back()));
    }
  }
  if (curve.initial_packing_fraction && !(*curve.initial_packing_fraction > 0.0 && *curve.initial_packing_fraction < 1.0))
    throw InputError(where + ".initial_packing_fraction", "must be in (0, 1)", to_message(*curve.initial_packing_fraction));
}

double UnloadReloadCycle::lowest_strain() const { return unloading.empty() ? reversal_strain : unloading.axial_strain.back(); }

CyclePoints cycle_points(const UnloadReloadCycle& c, double sigma_c) {
  CyclePoints p;
  p.axial_strain.push_back(c.reversal_strain);
  p.deviator_Pa.push_back(c.reversal_stress_Pa - sigma_c);
  for (const CurveBranch* b : {&c.unloading, &c.reloading})
    for (std::size_t i = 0; i < b->size(); ++i) {
      p.axial_strain.push_back(b->axial_strain[i]);
      p.deviator_Pa.push_back(b->axial_stress_Pa[i] - sigma_c);
    }
  return p;
}

CyclePoints match_cycle_points(const UnloadReloadCycle& other, const UnloadReloadCycle& reference, double sigma_c,
                               std::vector<std::size_t>* kept) {
  // other's unloading path (reversal first) with increasing strain, for interpolate().
  std::vector<double> ux{other.reversal_strain}, uy{other.reversal_stress_Pa};
  ux.insert(ux.end(), other.unloading.axial_strain.begin(), other.unloading.axial_strain.end());
  uy.insert(uy.end(), other.unloading.axial_stress_Pa.begin(), other.unloading.axial_stress_Pa.end());
  std::reverse(ux.begin(), ux.end());
  std::reverse(uy.begin(), uy.end());
  CyclePoints out;
  if (kept) kept->clear();
  std::size_t index = 0;
  auto add = [&](double strain, const std::vector<double>& x, const std::vector<double>& y) {
    if (const auto v = interpolate(x, y, strain)) {
      out.axial_strain.push_back(strain);
      out.deviator_Pa.push_back(*v - sigma_c);
      if (kept) kept->push_back(index);
    }
    ++index;
  };
  // other's reloading path, from the bottom of its unloading.
  std::vector<double> rx, ry;
  if (!other.unloading.empty()) {
    rx.push_back(other.unloading.axial_strain.back());
    ry.push_back(other.unloading.axial_stress_Pa.back());
  }
  rx.insert(rx.end(), other.reloading.axial_strain.begin(), other.reloading.axial_strain.end());
  ry.insert(ry.end(), other.reloading.axial_stress_Pa.begin(), other.reloading.axial_stress_Pa.end());
  if (other.reloading.empty()) rx.clear(), ry.clear();
  add(reference.reversal_strain, ux, uy);
  for (double e : reference.unloading.axial_strain) add(e, ux, uy);
  for (double e : reference.reloading.axial_strain) add(e, rx, ry);
  return out;
}

std::optional<double> interpolate(const std::vector<double>& x, const std::vector<double>& y, double at) {
  if (x.empty() || x.size() != y.size() || !(at >= x.front() && at <= x.back())) return std::nullopt;
  const auto it = std::lower_bound(x.begin(), x.end(), at);
  const auto j = static_cast<std::size_t>(it - x.begin());
  if (x[j] == at) return y[j];
  const double t = (at - x[j - 1]) / (x[j] - x[j - 1]);
  return y[j - 1] + t * (y[j] - y[j - 1]);
}

Curve resample(const Curve& curve, const std::vector<double>& strains, std::vector<std::size_t>* kept) {
  Curve out;
  if (kept) kept->clear();
  for (std::size_t i = 0; i < strains.size(); ++i) {
    const auto s = interpolate(curve.axial_strain, curve.axial_stress_Pa, strains[i]);
    if (!s) continue;
    out.axial_strain.push_back(strains[i]);
    out.axial_stress_Pa.push_back(*s);
    if (curve.has_volumetric_strain())
      out.volumetric_strain.push_back(*interpolate(curve.axial_strain, curve.volumetric_strain, strains[i]));
    if (kept) kept->push_back(i);
  }
  out.cycles = curve.cycles;
  out.initial_packing_fraction = curve.initial_packing_fraction;
  return out;
}

std::vector<double> deviator_stress(const Curve& curve, double confining_pressure_Pa) {
  std::vector<double> q(curve.axial_stress_Pa);
  for (double& v : q) v -= confining_pressure_Pa;
  return q;
}

double SimulatedBand::stress_se_Pa(std::size_t i) const {
  return replicates.empty() ? 0.0 : stress_sd_Pa.at(i) / std::sqrt(static_cast<double>(replicates.size()));
}

Curve SimulatedBand::mean_curve() const {
  Curve c;
  c.axial_strain = axial_strain;
  c.axial_stress_Pa = stress_mean_Pa;
  c.volumetric_strain = volumetric_mean;
  return c;
}

SimulatedBand make_band(const std::vector<Curve>& replicates, const std::vector<double>& strain_grid) {
  if (replicates.empty()) throw InputError("make_band.replicates", "needs at least one replicate curve", "none");
  for (std::size_t k = 0; k < replicates.size(); ++k) {
    validate_curve(replicates[k], "replicate[" + std::to_string(k) + "]");
    if (replicates[k].size() < 2)
      throw InputError("replicate[" + std::to_string(k) + "]", "needs at least 2 points",
                       std::to_string(replicates[k].size()));
  }
  for (std::size_t i = 1; i < strain_grid.size(); ++i)
    if (!(strain_grid[i] > strain_grid[i - 1]))
      throw InputError("make_band.strain_grid[" + std::to_string(i) + "]", "must increase strictly",
                       to_message(strain_grid[i]));
  double lo = replicates.front().axial_strain.front(), hi = replicates.front().axial_strain.back();
  bool all_volumetric = true;
  for (const auto& r : replicates) {
    lo = std::max(lo, r.axial_strain.front());
    hi = std::min(hi, r.axial_strain.back());
    all_volumetric = all_volumetric && r.has_volumetric_strain();
  }
  SimulatedBand band;
  for (std::size_t i = 0; i < strain_grid.size(); ++i)
    if (strain_grid[i] >= lo && strain_grid[i] <= hi) {
      band.axial_strain.push_back(strain_grid[i]);
      band.grid_index.push_back(i);
    }
  for (const auto& r : replicates) {
    Curve c = resample(r, band.axial_strain);
    if (!all_volumetric) c.volumetric_strain.clear();
    band.replicates.push_back(std::move(c));
  }
  const std::size_t n = band.axial_strain.size();
  std::vector<double> values(replicates.size());
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t k = 0; k < replicates.size(); ++k) values[k] = band.replicates[k].axial_stress_Pa[i];
    const auto s = sample_stats(values);
    band.stress_mean_Pa.push_back(s.mean);
    band.stress_sd_Pa.push_back(s.sd);
    if (all_volumetric) {
      for (std::size_t k = 0; k < replicates.size(); ++k) values[k] = band.replicates[k].volumetric_strain[i];
      const auto v = sample_stats(values);
      band.volumetric_mean.push_back(v.mean);
      band.volumetric_sd.push_back(v.sd);
    }
  }
  return band;
}

}  // namespace granevo::calibration
