#include "granevo/dem/analysis.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace granevo::dem {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Indices of the monotonic loading branch (an unload-reload cycle, if any, left out).
std::vector<std::size_t> loading_branch(const StressStrainCurve& c) {
  std::vector<std::size_t> idx;
  double reached = -std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < c.size(); ++i)
    if (c.phase[i] == static_cast<int>(LoadPhase::Loading) && c.axial_strain[i] > reached - 1e-15)
      idx.push_back(i), reached = c.axial_strain[i];
  return idx;
}

double stress_at_zero(const StressStrainCurve& c) { return c.size() ? c.axial_stress_Pa.front() : kNaN; }
}  // namespace

void StressStrainCurve::check() const {
  const std::size_t n = axial_strain.size();
  if (axial_stress_Pa.size() != n || lateral_stress_Pa.size() != n || volumetric_strain.size() != n ||
      packing_fraction.size() != n || phase.size() != n || !(cycle.empty() || cycle.size() == n))
    throw std::invalid_argument("StressStrainCurve: columns of different lengths");
}

std::vector<int> cycle_indices(const StressStrainCurve& c) {
  if (c.cycle.size() == c.size()) return c.cycle;
  std::vector<int> out(c.size(), 0);
  int completed = 0, current = -1;
  int previous = static_cast<int>(LoadPhase::Loading);
  for (std::size_t i = 0; i < c.size(); ++i) {
    const int ph = c.phase[i];
    if (ph == static_cast<int>(LoadPhase::Unloading) && previous != ph) current = completed++;
    if (ph == static_cast<int>(LoadPhase::Loading)) out[i] = completed;
    else out[i] = std::max(current, 0);
    previous = ph;
  }
  return out;
}

LineFit fit_line(const std::vector<double>& x, const std::vector<double>& y) {
  LineFit f;
  const std::size_t n = std::min(x.size(), y.size());
  f.points = static_cast<int>(n);
  if (n < 2) {
    f.slope = f.intercept = f.slope_stderr = kNaN;
    return f;
  }
  double mx = 0, my = 0;
  for (std::size_t i = 0; i < n; ++i) mx += x[i], my += y[i];
  mx /= n, my /= n;
  double sxx = 0, sxy = 0;
  for (std::size_t i = 0; i < n; ++i) sxx += (x[i] - mx) * (x[i] - mx), sxy += (x[i] - mx) * (y[i] - my);
  if (sxx <= 0) {
    f.slope = f.intercept = f.slope_stderr = kNaN;
    return f;
  }
  f.slope = sxy / sxx;
  f.intercept = my - f.slope * mx;
  if (n > 2) {
    double ss = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const double r = y[i] - f.intercept - f.slope * x[i];
      ss += r * r;
    }
    f.slope_stderr = std::sqrt(ss / static_cast<double>(n - 2) / sxx);
  }
  return f;
}

HyperbolicFit fit_hyperbola(const std::vector<double>& eps, const std::vector<double>& q) {
  HyperbolicFit h;
  h.initial_modulus_Pa = h.a = h.b = h.rms_residual_Pa = kNaN;
  const std::size_t n = std::min(eps.size(), q.size());
  // Start: linearised fit eps/q = a + b eps on the points where q is clearly positive.
  std::vector<double> xs, ys;
  const double qmax = n ? *std::max_element(q.begin(), q.begin() + static_cast<long>(n)) : 0.0;
  for (std::size_t i = 0; i < n; ++i)
    if (eps[i] > 0 && q[i] > 0.1 * qmax) xs.push_back(eps[i]), ys.push_back(eps[i] / q[i]);
  LineFit start = fit_line(xs, ys);
  if (!(std::isfinite(start.intercept) && start.intercept > 0)) {
    // Nearly linear data: start from the slope through the origin.
    double sxy = 0, sxx = 0;
    for (std::size_t i = 0; i < n; ++i) sxy += eps[i] * q[i], sxx += eps[i] * eps[i];
    if (!(sxy > 0)) return h;
    start.intercept = sxx / sxy;
    start.slope = 0.0;
  }
  double a = start.intercept, b = std::max(start.slope, 0.0);
  auto sse = [&](double aa, double bb) {
    double s = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const double d = aa + bb * eps[i];
      const double r = q[i] - eps[i] / d;
      s += r * r;
    }
    return s;
  };
  double current = sse(a, b);
  double lambda = 1e-3;
  for (int it = 0; it < 200; ++it) {
    // Levenberg-Marquardt on (a, b); residual r = q - eps/(a + b eps).
    double jtj[2][2] = {{0, 0}, {0, 0}}, jtr[2] = {0, 0};
    for (std::size_t i = 0; i < n; ++i) {
      const double d = a + b * eps[i];
      const double model = eps[i] / d;
      const double r = q[i] - model;
      const double ja = eps[i] / (d * d);          // -d(model)/da = +eps/d^2 -> d r / d a
      const double jb = eps[i] * eps[i] / (d * d);
      jtj[0][0] += ja * ja, jtj[0][1] += ja * jb, jtj[1][1] += jb * jb;
      jtr[0] -= ja * r, jtr[1] -= jb * r;  // -J^T r with J = dr/dp
    }
    jtj[1][0] = jtj[0][1];
    bool improved = false;
    for (int tries = 0; tries < 20 && !improved; ++tries) {
      const double m00 = jtj[0][0] * (1 + lambda), m11 = jtj[1][1] * (1 + lambda), m01 = jtj[0][1];
      const double det = m00 * m11 - m01 * m01;
      if (!(std::abs(det) > 0)) break;
      // Solve (J^T J + lambda diag) step = -J^T r.
      const double da = (m11 * jtr[0] - m01 * jtr[1]) / det;
      const double db = (m00 * jtr[1] - m01 * jtr[0]) / det;
      const double na = a + da, nb = b + db;
      bool valid = na > 0;
      for (std::size_t i = 0; i < n && valid; ++i) valid = na + nb * eps[i] > 0;
      const double next = valid ? sse(na, nb) : std::numeric_limits<double>::infinity();
      if (next < current) {
        const double rel = (current - next) / std::max(current, 1e-300);
        a = na, b = nb, current = next, lambda = std::max(lambda / 10, 1e-12), improved = true;
        if (rel < 1e-12) it = 1000;
      } else {
        lambda *= 10;
      }
    }
    if (!improved) break;
  }
  h.a = a, h.b = b;
  h.initial_modulus_Pa = 1.0 / a;
  h.rms_residual_Pa = n ? std::sqrt(current / static_cast<double>(n)) : kNaN;
  h.converged = std::isfinite(h.initial_modulus_Pa);
  return h;
}

double secant_modulus(const StressStrainCurve& c, double strain) {
  const auto idx = loading_branch(c);
  for (std::size_t k = 1; k < idx.size(); ++k) {
    const std::size_t i = idx[k], j = idx[k - 1];
    if (c.axial_strain[i] >= strain) {
      const double e0 = c.axial_strain[j], e1 = c.axial_strain[i];
      const double t = e1 > e0 ? (strain - e0) / (e1 - e0) : 1.0;
      const double s = c.axial_stress_Pa[j] + t * (c.axial_stress_Pa[i] - c.axial_stress_Pa[j]);
      return (s - stress_at_zero(c)) / strain;
    }
  }
  return kNaN;
}

LineFit window_slope(const StressStrainCurve& c, double window) {
  std::vector<double> x, y;
  for (std::size_t i : loading_branch(c))
    if (c.axial_strain[i] <= window * (1 + 1e-9)) x.push_back(c.axial_strain[i]), y.push_back(c.axial_stress_Pa[i]);
  LineFit line = fit_line(x, y);
  // A curve that stops short of the window cannot give its slope.
  if (x.empty() || x.back() < 0.9 * window) line.slope = line.intercept = line.slope_stderr = kNaN;
  return line;
}

Moduli analyse_moduli(const StressStrainCurve& c, const AnalysisSettings& s) {
  c.check();
  Moduli m;
  const auto idx = loading_branch(c);
  const LineFit line = window_slope(c, s.window_strain);
  m.initial_slope_Pa = line.slope;
  m.window_points = line.points;
  const LineFit small = window_slope(c, s.small_strain_window);
  m.small_strain_slope_Pa = small.slope;
  m.small_window_points = small.points;
  for (double e : s.secant_strains) m.secants.push_back({e, secant_modulus(c, e)});

  std::vector<double> he, hq;
  const double s0 = stress_at_zero(c);
  for (std::size_t i : idx)
    if (c.axial_strain[i] <= s.hyperbolic_max_strain * (1 + 1e-9))
      he.push_back(c.axial_strain[i]), hq.push_back(c.axial_stress_Pa[i] - s0);
  const HyperbolicFit h = fit_hyperbola(he, hq);
  m.hyperbolic_Pa = h.initial_modulus_Pa;
  m.hyperbolic_rms_Pa = h.rms_residual_Pa;

  // Per cycle: the unloading and reloading branches, the reversal before them.
  const std::vector<int> cycle = cycle_indices(c);
  struct Branches {
    std::vector<double> ux, uy, rx, ry;
    double reversal_strain = kNaN, reversal_stress = kNaN;
  };
  std::vector<Branches> branches;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const int ph = c.phase[i];
    if (ph == static_cast<int>(LoadPhase::Loading)) continue;
    const auto k = static_cast<std::size_t>(std::max(cycle[i], 0));
    if (branches.size() <= k) branches.resize(k + 1);
    Branches& b = branches[k];
    if (ph == static_cast<int>(LoadPhase::Unloading)) {
      if (b.ux.empty() && i > 0) b.reversal_strain = c.axial_strain[i - 1], b.reversal_stress = c.axial_stress_Pa[i - 1];
      b.ux.push_back(c.axial_strain[i]), b.uy.push_back(c.axial_stress_Pa[i]);
    } else {
      b.rx.push_back(c.axial_strain[i]), b.ry.push_back(c.axial_stress_Pa[i]);
    }
  }
  for (std::size_t k = 0; k < branches.size(); ++k) {
    const Branches& b = branches[k];
    if (b.ux.empty()) continue;  // a reloading branch without unloading is no cycle
    CycleModulus cm;
    cm.cycle = static_cast<int>(k);
    cm.reversal_strain = b.reversal_strain, cm.reversal_stress_Pa = b.reversal_stress;
    const auto lowest = std::min_element(b.ux.begin(), b.ux.end()) - b.ux.begin();
    cm.turning_strain = b.ux[lowest], cm.turning_stress_Pa = b.uy[lowest];
    cm.unloading_points = static_cast<int>(b.ux.size());
    cm.reloading_points = static_cast<int>(b.rx.size());
    cm.unloading_Pa = b.ux.size() >= 3 ? fit_line(b.ux, b.uy).slope : kNaN;
    cm.reloading_Pa = b.rx.size() >= 3 ? fit_line(b.rx, b.ry).slope : kNaN;
    const double span = cm.reversal_strain - cm.turning_strain;
    cm.secant_Pa = span > 0 ? (cm.reversal_stress_Pa - cm.turning_stress_Pa) / span : kNaN;
    m.cycles.push_back(cm);
  }
  if (!m.cycles.empty()) m.unload_reload_Pa = m.cycles.front().unloading_Pa, m.reload_Pa = m.cycles.front().reloading_Pa;
  return m;
}

double modulus_of(const Moduli& m, ModulusEstimator e, const AnalysisSettings& s) {
  switch (e) {
    case ModulusEstimator::SmallStrainSlope: return m.small_strain_slope_Pa;
    case ModulusEstimator::InitialSlope: return m.initial_slope_Pa;
    case ModulusEstimator::Secant:
      for (const auto& sec : m.secants)
        if (std::abs(sec.strain - s.window_strain) <= 1e-12) return sec.modulus_Pa;
      return kNaN;
    case ModulusEstimator::Hyperbolic: return m.hyperbolic_Pa;
    case ModulusEstimator::UnloadReload: return m.unload_reload_Pa;
  }
  return kNaN;
}

CurveFigures curve_figures(const StressStrainCurve& c, double p0) {
  c.check();
  CurveFigures f;
  if (!c.size()) return f;
  double ss = 0;
  for (std::size_t i = 0; i < c.size(); ++i) {
    if (c.axial_stress_Pa[i] > f.peak_axial_stress_Pa) f.peak_axial_stress_Pa = c.axial_stress_Pa[i], f.strain_at_peak = c.axial_strain[i];
    f.peak_deviator_Pa = std::max(f.peak_deviator_Pa, c.axial_stress_Pa[i] - c.lateral_stress_Pa[i]);
    const double err = c.lateral_stress_Pa[i] / p0 - 1.0;
    f.lateral_stress_max_error = std::max(f.lateral_stress_max_error, std::abs(err));
    ss += err * err;
    f.lateral_stress_mean_Pa += c.lateral_stress_Pa[i];
  }
  f.lateral_stress_mean_Pa /= static_cast<double>(c.size());
  f.lateral_stress_rms_error = std::sqrt(ss / static_cast<double>(c.size()));
  f.final_volumetric_strain = c.volumetric_strain.back();
  return f;
}

Statistics statistics(const std::vector<double>& values) {
  Statistics s;
  double sum = 0;
  for (double v : values)
    if (std::isfinite(v)) sum += v, ++s.n;
  if (!s.n) {
    s.mean = s.stddev = s.stderr_mean = kNaN;
    return s;
  }
  s.mean = sum / s.n;
  double ss = 0;
  for (double v : values)
    if (std::isfinite(v)) ss += (v - s.mean) * (v - s.mean);
  s.stddev = s.n > 1 ? std::sqrt(ss / (s.n - 1)) : kNaN;
  s.stderr_mean = s.n > 1 ? s.stddev / std::sqrt(static_cast<double>(s.n)) : kNaN;
  return s;
}

}  // namespace granevo::dem
