#include "granevo/calibration/response.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "granevo/error.hpp"

namespace granevo::calibration {

namespace {

constexpr std::size_t kOff = std::numeric_limits<std::size_t>::max();

bool is_volumetric(const std::string& key) { return key.rfind("volumetric", 0) == 0; }

// Monotone piecewise cubic Hermite interpolation (Fritsch-Carlson, the end slopes as SciPy's
// PCHIP) of every feature at once: nodes x (sorted, distinct), values y[node] (one vector per
// node). It never overshoots the nodes' values, so a response that saturates between two
// screened values is not turned into a bulge beyond them, as a parabola through three
// unevenly spaced points does.
Eigen::VectorXd pchip(const std::vector<double>& x, const std::vector<Eigen::VectorXd>& y, double at) {
  const std::size_t m = x.size();
  if (m == 1) return y[0];
  at = std::clamp(at, x.front(), x.back());
  std::size_t k = 0;
  while (k + 2 < m && at > x[k + 1]) ++k;
  const double h = x[k + 1] - x[k], t = (at - x[k]) / h;
  if (m == 2) return (1.0 - t) * y[0] + t * y[1];
  const auto nf = y[0].size();
  std::vector<double> hs(m - 1);
  for (std::size_t i = 0; i + 1 < m; ++i) hs[i] = x[i + 1] - x[i];
  Eigen::VectorXd out(nf);
  for (Eigen::Index f = 0; f < nf; ++f) {
    std::vector<double> d(m - 1), slope(m);
    for (std::size_t i = 0; i + 1 < m; ++i) d[i] = (y[i + 1](f) - y[i](f)) / hs[i];
    for (std::size_t i = 1; i + 1 < m; ++i) {
      if (d[i - 1] * d[i] <= 0.0) {
        slope[i] = 0.0;
      } else {
        const double w1 = 2.0 * hs[i] + hs[i - 1], w2 = hs[i] + 2.0 * hs[i - 1];
        slope[i] = (w1 + w2) / (w1 / d[i - 1] + w2 / d[i]);
      }
    }
    auto end = [](double h0, double h1, double d0, double d1) {
      double s = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1);
      if (s * d0 <= 0.0) s = 0.0;
      else if (d0 * d1 <= 0.0 && std::fabs(s) > 3.0 * std::fabs(d0)) s = 3.0 * d0;
      return s;
    };
    slope[0] = end(hs[0], hs[1], d[0], d[1]);
    slope[m - 1] = end(hs[m - 2], hs[m - 3], d[m - 2], d[m - 3]);
    const double t2 = t * t, t3 = t2 * t;
    out(f) = (2 * t3 - 3 * t2 + 1) * y[k](f) + (t3 - 2 * t2 + t) * h * slope[k] + (-2 * t3 + 3 * t2) * y[k + 1](f) +
             (t3 - t2) * h * slope[k + 1];
  }
  return out;
}

std::map<std::string, Eigen::Index> key_index(const std::vector<std::string>& keys) {
  std::map<std::string, Eigen::Index> m;
  for (std::size_t i = 0; i < keys.size(); ++i) m.emplace(keys[i], static_cast<Eigen::Index>(i));
  return m;
}

// Aligns a point's features with the base's keys: values of keys the point lacks are NaN.
Eigen::VectorXd aligned_mean(const FeatureSamples& point, const FeatureSamples& base) {
  Eigen::VectorXd out = Eigen::VectorXd::Constant(static_cast<Eigen::Index>(base.keys.size()),
                                                  std::numeric_limits<double>::quiet_NaN());
  if (point.samples.rows() == 0) return out;
  const Eigen::VectorXd m = point.mean();
  const auto idx = key_index(point.keys);
  for (std::size_t f = 0; f < base.keys.size(); ++f)
    if (auto it = idx.find(base.keys[f]); it != idx.end()) out(static_cast<Eigen::Index>(f)) = m(it->second);
  return out;
}

}  // namespace

double ResponseTarget::base_chi2() const {
  double chi2 = 0.0;
  for (const auto& t : experiments) {
    const Eigen::VectorXd r = t.base_mean - t.measured;
    chi2 += r.dot(t.sigma.ldlt().solve(r));
  }
  return chi2;
}

int ResponseTarget::n_features() const {
  int n = 0;
  for (const auto& t : experiments) n += static_cast<int>(t.keys.size());
  return n;
}

EffectResponse::EffectResponse(std::vector<double> x_off, const std::vector<ScreenedExperiment>& screened,
                               std::vector<ScreeningPoint> points, const ResponseOptions& options)
    : x_off_(std::move(x_off)), screened_(screened), points_(std::move(points)), options_(options) {
  if (!(options_.model_error >= 0.0) || !(options_.bound_sigmas >= 0.0) || options_.grid < 3)
    throw InputError("response options", "need model_error >= 0, bound_sigmas >= 0, grid >= 3",
                     to_message(options_.model_error) + ", " + to_message(options_.bound_sigmas) + ", " +
                         std::to_string(options_.grid));
  const std::size_t ns = screened_.size();
  g_.assign(points_.size(), std::vector<Eigen::VectorXd>(ns));
  var_.assign(points_.size(), std::vector<Eigen::VectorXd>(ns));

  // The decorrelation of same-seed runs: per-seed changes scatter with variance
  // rho x 2 x (one replicate's variance).
  double num = 0.0, den = 0.0;
  for (std::size_t j = 0; j < points_.size(); ++j) {
    const auto& p = points_[j];
    if (!p.ok) continue;
    if (p.experiments.size() != ns) throw InputError("screening point", "must cover every screened experiment", std::to_string(p.experiments.size()));
    for (std::size_t s = 0; s < ns; ++s) {
      const FeatureSamples& base = screened_[s].base;
      const FeatureSamples& here = p.experiments[s];
      if (here.keys != base.keys || s >= p.seeds.size()) continue;
      std::vector<std::pair<Eigen::Index, Eigen::Index>> pairs;  // rows (point, base) with the same seed
      for (std::size_t a = 0; a < p.seeds[s].size(); ++a)
        for (std::size_t b = 0; b < screened_[s].seeds.size(); ++b)
          if (p.seeds[s][a] == screened_[s].seeds[b]) pairs.push_back({static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(b)});
      if (pairs.size() < 2) continue;
      const auto nf = static_cast<Eigen::Index>(base.keys.size());
      for (Eigen::Index f = 0; f < nf; ++f) {
        std::vector<double> d;
        for (const auto& [a, b] : pairs) d.push_back((here.samples(a, f) - base.samples(b, f)) / base.scale(f));
        double m = 0.0;
        for (double v : d) m += v;
        m /= static_cast<double>(d.size());
        double ss = 0.0;
        for (double v : d) ss += (v - m) * (v - m);
        num += ss;
        den += 2.0 * screened_[s].relative_variance(f) * static_cast<double>(d.size() - 1);
      }
    }
  }
  rho_ = den > 0.0 ? std::clamp(num / den, 0.02, 1.0) : 1.0;

  for (std::size_t j = 0; j < points_.size(); ++j) {
    const auto& p = points_[j];
    if (!p.ok) continue;
    for (std::size_t s = 0; s < ns; ++s) {
      const FeatureSamples& base = screened_[s].base;
      const Eigen::VectorXd m = aligned_mean(p.experiments[s], base);
      const Eigen::VectorXd m0 = base.mean();
      const double k_point = std::max<double>(1.0, static_cast<double>(p.experiments[s].samples.rows()));
      const double k_base = std::max<double>(1.0, static_cast<double>(base.samples.rows()));
      Eigen::VectorXd g(m.size()), v(m.size());
      for (Eigen::Index f = 0; f < m.size(); ++f) {
        if (std::isfinite(m(f))) {
          g(f) = (m(f) - m0(f)) / base.scale(f);
          v(f) = rho_ * screened_[s].relative_variance(f) * (1.0 / k_point + 1.0 / k_base);
        } else {
          g(f) = 0.0;
          v(f) = 1.0;  // not simulated there: unknown, +-100 %
        }
      }
      g_[j][s] = std::move(g);
      var_[j][s] = std::move(v);
    }
  }

  // Axes: the off value plus the points that move only this parameter.
  axes_.resize(x_off_.size());
  for (std::size_t i = 0; i < x_off_.size(); ++i) {
    std::vector<std::pair<double, std::size_t>> nodes{{x_off_[i], kOff}};
    for (std::size_t j = 0; j < points_.size(); ++j) {
      const auto& p = points_[j];
      if (!p.ok || p.x.size() != x_off_.size()) continue;
      bool only_i = true;
      for (std::size_t k = 0; k < x_off_.size(); ++k)
        if (k != i && std::fabs(p.x[k] - x_off_[k]) > 1e-9) only_i = false;
      if (!only_i || std::fabs(p.x[i] - x_off_[i]) <= 1e-9) continue;
      if (std::any_of(nodes.begin(), nodes.end(), [&](const auto& n) { return std::fabs(n.first - p.x[i]) <= 1e-9; })) continue;
      nodes.push_back({p.x[i], j});
    }
    std::sort(nodes.begin(), nodes.end());
    for (const auto& [x, j] : nodes) axes_[i].x.push_back(x), axes_[i].point.push_back(j);
  }
}

bool EffectResponse::usable() const {
  return std::any_of(points_.begin(), points_.end(), [](const ScreeningPoint& p) { return p.ok; });
}

Eigen::VectorXd EffectResponse::screened_change(std::size_t s, const std::vector<double>& x, Eigen::VectorXd& var) const {
  const auto nf = static_cast<Eigen::Index>(screened_[s].base.keys.size());
  Eigen::VectorXd g = Eigen::VectorXd::Zero(nf);
  var = Eigen::VectorXd::Zero(nf);
  if (x_off_.empty()) {  // a switch: the one point that succeeded is the change
    for (std::size_t j = 0; j < points_.size(); ++j)
      if (points_[j].ok) {
        var = var_[j][s];
        return g_[j][s];
      }
    var = Eigen::VectorXd::Ones(nf);
    return g;
  }
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    const Axis& a = axes_[i];
    if (a.x.size() < 2) continue;
    const double at = std::clamp(i < x.size() ? x[i] : x_off_[i], a.x.front(), a.x.back());
    // Values at the nodes: g = 0 at the off value, exactly (same seeds, same model).
    std::vector<Eigen::VectorXd> y;
    for (std::size_t node = 0; node < a.x.size(); ++node)
      y.push_back(a.point[node] == kOff ? Eigen::VectorXd::Zero(nf) : g_[a.point[node]][s]);
    g += pchip(a.x, y, at);
    // The noise of the interpolated change, as for linear interpolation between the two
    // nodes that bracket x.
    std::size_t k = 0;
    while (k + 2 < a.x.size() && at > a.x[k + 1]) ++k;
    const double t = (at - a.x[k]) / (a.x[k + 1] - a.x[k]);
    for (const auto& [node, w] : {std::pair<std::size_t, double>{k, 1.0 - t}, {k + 1, t}})
      if (a.point[node] != kOff) var += (w * w) * var_[a.point[node]][s];
  }
  return g;
}

EffectResponse::Change EffectResponse::change(const TargetExperiment& t, const std::vector<double>& x) const {
  // The screened experiments that stand for this one: itself, or its neighbours in log
  // pressure among the screened experiments of its group.
  std::vector<std::pair<std::size_t, double>> sources;
  for (std::size_t s = 0; s < screened_.size(); ++s)
    if (screened_[s].id == t.id) sources = {{s, 1.0}};
  if (sources.empty()) {
    std::vector<std::size_t> group;
    for (std::size_t s = 0; s < screened_.size(); ++s)
      if (screened_[s].group == t.group) group.push_back(s);
    std::sort(group.begin(), group.end(), [&](std::size_t a, std::size_t b) {
      return screened_[a].confining_pressure_Pa < screened_[b].confining_pressure_Pa;
    });
    const double lp = std::log(t.confining_pressure_Pa);
    if (!group.empty()) {
      if (lp <= std::log(screened_[group.front()].confining_pressure_Pa)) {
        sources = {{group.front(), 1.0}};
      } else if (lp >= std::log(screened_[group.back()].confining_pressure_Pa)) {
        sources = {{group.back(), 1.0}};
      } else {
        for (std::size_t k = 0; k + 1 < group.size(); ++k) {
          const double a = std::log(screened_[group[k]].confining_pressure_Pa);
          const double b = std::log(screened_[group[k + 1]].confining_pressure_Pa);
          if (lp >= a && lp <= b) {
            const double w = b > a ? (lp - a) / (b - a) : 0.5;
            sources = {{group[k], 1.0 - w}, {group[k + 1], w}};
            break;
          }
        }
      }
    }
  }
  const auto nf = static_cast<Eigen::Index>(t.keys.size());
  Change out{Eigen::VectorXd::Zero(nf), Eigen::VectorXd::Ones(nf)};
  if (sources.empty()) return out;  // a group never screened: unknown
  out.var.setZero();
  Eigen::VectorXd weight = Eigen::VectorXd::Zero(nf);
  for (const auto& [s, w] : sources) {
    Eigen::VectorXd v;
    const Eigen::VectorXd g = screened_change(s, x, v);
    const auto idx = key_index(screened_[s].base.keys);
    for (Eigen::Index f = 0; f < nf; ++f) {
      const auto it = idx.find(t.keys[static_cast<std::size_t>(f)]);
      if (it == idx.end()) continue;
      out.g(f) += w * g(it->second);
      out.var(f) += w * w * v(it->second);
      weight(f) += w;
    }
  }
  for (Eigen::Index f = 0; f < nf; ++f) {
    if (weight(f) <= 0.0) {
      out.g(f) = 0.0, out.var(f) = 1.0;  // this bin was not screened: unknown
      continue;
    }
    out.g(f) /= weight(f);
    out.var(f) /= weight(f) * weight(f);
    const double lambda = is_volumetric(t.keys[static_cast<std::size_t>(f)]) ? lambda_volumetric_ : lambda_stress_;
    out.g(f) *= lambda;
    out.var(f) = lambda * lambda * out.var(f) + std::pow(options_.model_error * out.g(f), 2);
  }
  return out;
}

void EffectResponse::calibrate_transfer(const ResponseTarget& target, const std::vector<std::vector<double>>& points,
                                        const std::vector<std::vector<FeatureSamples>>& observed) {
  if (points.size() != observed.size()) throw InputError("calibrate_transfer", "needs one observation per point", std::to_string(observed.size()));
  const double saved_s = lambda_stress_, saved_v = lambda_volumetric_;
  lambda_stress_ = lambda_volumetric_ = 1.0;
  double sxy[2] = {0, 0}, sxx[2] = {0, 0};
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (observed[i].size() != target.experiments.size()) continue;
    for (std::size_t e = 0; e < target.experiments.size(); ++e) {
      const TargetExperiment& t = target.experiments[e];
      const FeatureSamples& o = observed[i][e];
      if (o.keys != t.keys || o.samples.rows() == 0) continue;
      const Change c = change(t, points[i]);
      const Eigen::VectorXd m = o.mean();
      const double k = static_cast<double>(o.samples.rows());
      for (Eigen::Index f = 0; f < m.size(); ++f) {
        const double g_obs = (m(f) - t.base_mean(f)) / t.scale(f);
        const double v = rho_ * t.relative_variance(f) * 2.0 / k + c.var(f);
        if (!(v > 0.0)) continue;
        const int b = is_volumetric(t.keys[static_cast<std::size_t>(f)]) ? 1 : 0;
        sxy[b] += g_obs * c.g(f) / v;
        sxx[b] += c.g(f) * c.g(f) / v;
      }
    }
  }
  // Only where the predicted change is clearly resolved (sum of squared z over 4) is the
  // factor learnt; it stays within a factor of ten of the screening's prediction.
  lambda_stress_ = sxx[0] > 4.0 ? std::clamp(sxy[0] / sxx[0], 0.1, 10.0) : saved_s;
  lambda_volumetric_ = sxx[1] > 4.0 ? std::clamp(sxy[1] / sxx[1], 0.1, 10.0) : saved_v;
}

bool EffectResponse::add_full_design_point(const ResponseTarget& target, const std::vector<double>& x,
                                           const std::vector<FeatureSamples>& observed) {
  if (x_off_.size() != 1 || x.size() != 1 || observed.size() != target.experiments.size()) return false;
  if (std::fabs(x[0] - x_off_[0]) <= 1e-9) return false;
  const std::size_t ns = screened_.size();
  std::vector<Eigen::VectorXd> g(ns), var(ns);
  bool matched = false;
  for (std::size_t s = 0; s < ns; ++s) {
    // The screening's own prediction first: kept where the full design has no such feature.
    g[s] = screened_change(s, x, var[s]);
    const auto& keys = screened_[s].base.keys;
    for (std::size_t e = 0; e < target.experiments.size(); ++e) {
      const TargetExperiment& t = target.experiments[e];
      const FeatureSamples& o = observed[e];
      if (t.id != screened_[s].id || o.keys != t.keys || o.samples.rows() == 0) continue;
      const auto idx = key_index(t.keys);
      const Eigen::VectorXd m = o.mean();
      const double k = static_cast<double>(o.samples.rows());
      for (std::size_t f = 0; f < keys.size(); ++f) {
        const auto it = idx.find(keys[f]);
        if (it == idx.end() || !std::isfinite(m(it->second))) continue;
        const Eigen::Index j = it->second;
        const double lambda = is_volumetric(keys[f]) ? lambda_volumetric_ : lambda_stress_;
        g[s](static_cast<Eigen::Index>(f)) = (m(j) - t.base_mean(j)) / t.scale(j) / lambda;
        var[s](static_cast<Eigen::Index>(f)) = rho_ * t.relative_variance(j) * 2.0 / k / (lambda * lambda);
        matched = true;
      }
    }
  }
  if (!matched) return false;
  ScreeningPoint p;
  p.x = x;
  p.ok = true;  // its experiments stay empty: it is a node, not a screening evaluation
  points_.push_back(std::move(p));
  g_.push_back(std::move(g));
  var_.push_back(std::move(var));
  const std::size_t j = points_.size() - 1;
  Axis& a = axes_[0];
  const auto at = std::find_if(a.x.begin(), a.x.end(), [&](double v) { return std::fabs(v - x[0]) <= 1e-9; });
  if (at != a.x.end()) {
    a.point[static_cast<std::size_t>(at - a.x.begin())] = j;  // the full design replaces the screening there
  } else {
    const auto pos = static_cast<std::size_t>(std::lower_bound(a.x.begin(), a.x.end(), x[0]) - a.x.begin());
    a.x.insert(a.x.begin() + static_cast<std::ptrdiff_t>(pos), x[0]);
    a.point.insert(a.point.begin() + static_cast<std::ptrdiff_t>(pos), j);
  }
  return true;
}

namespace {

struct PreparedTarget {
  const ResponseTarget* target;
  std::vector<Eigen::LDLT<Eigen::MatrixXd>> ldlt;
  double base_chi2 = 0.0;
  explicit PreparedTarget(const ResponseTarget& t) : target(&t) {
    for (const auto& e : t.experiments) {
      ldlt.emplace_back(e.sigma);
      const Eigen::VectorXd r = e.base_mean - e.measured;
      base_chi2 += r.dot(ldlt.back().solve(r));
    }
  }
};

ResponseFit evaluate(const PreparedTarget& p, const std::vector<ResponseTerm>& terms, const std::vector<std::vector<double>>& x) {
  ResponseFit fit;
  fit.x = x;
  double var_gain = 0.0;
  for (std::size_t e = 0; e < p.target->experiments.size(); ++e) {
    const TargetExperiment& t = p.target->experiments[e];
    Eigen::VectorXd g = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(t.keys.size()));
    Eigen::VectorXd v = Eigen::VectorXd::Zero(g.size());
    for (std::size_t k = 0; k < terms.size(); ++k) {
      const EffectResponse::Change c = terms[k].effect->change(t, x[k]);
      g += c.g;
      v += c.var;
    }
    const Eigen::VectorXd r = t.base_mean + t.scale.cwiseProduct(g) - t.measured;
    const Eigen::VectorXd a = p.ldlt[e].solve(r);
    const double chi2 = r.dot(a);
    fit.experiment_chi2.push_back(chi2);
    fit.chi2 += chi2;
    var_gain += 4.0 * (a.cwiseProduct(t.scale)).cwiseAbs2().dot(v);
  }
  fit.gain = p.base_chi2 - fit.chi2;
  fit.gain_sd = std::sqrt(var_gain);
  return fit;
}

}  // namespace

ResponseFit predict_response(const ResponseTarget& target, const std::vector<ResponseTerm>& terms,
                             const std::vector<std::vector<double>>& x, const ResponseOptions& options) {
  if (x.size() != terms.size()) throw InputError("predict_response", "needs one x per effect", std::to_string(x.size()));
  const PreparedTarget p(target);
  ResponseFit f = evaluate(p, terms, x);
  f.optimistic_gain = f.gain + options.bound_sigmas * f.gain_sd;
  return f;
}

ResponseFit best_response(const ResponseTarget& target, const std::vector<ResponseTerm>& terms, const ResponseOptions& options) {
  for (const auto& t : terms)
    if (!t.effect) throw InputError("best_response", "needs an effect per term", "null");
  const PreparedTarget p(target);
  std::vector<std::vector<double>> x;
  std::vector<std::pair<std::size_t, std::size_t>> axes;  // (term, parameter)
  for (std::size_t k = 0; k < terms.size(); ++k) {
    x.push_back(terms[k].effect->x_off());
    for (int i = 0; i < terms[k].effect->dimension(); ++i) axes.push_back({k, static_cast<std::size_t>(i)});
  }
  ResponseFit best = evaluate(p, terms, x);
  double bound = best.gain + options.bound_sigmas * best.gain_sd;
  auto consider = [&](const std::vector<std::vector<double>>& at) {
    ResponseFit f = evaluate(p, terms, at);
    bound = std::max(bound, f.gain + options.bound_sigmas * f.gain_sd);
    if (f.gain > best.gain) best = std::move(f);
  };
  if (axes.size() == 1) {
    const int n = options.grid;
    for (int i = 0; i < n; ++i) {
      auto at = x;
      at[axes[0].first][axes[0].second] = static_cast<double>(i) / (n - 1);
      consider(at);
    }
  } else if (axes.size() == 2) {
    const int n = std::min(options.grid, 41);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        auto at = x;
        at[axes[0].first][axes[0].second] = static_cast<double>(i) / (n - 1);
        at[axes[1].first][axes[1].second] = static_cast<double>(j) / (n - 1);
        consider(at);
      }
  } else if (axes.size() > 2) {
    // Coordinate search: three sweeps of 41-point line searches from the off values.
    const int n = 41;
    for (int sweep = 0; sweep < 3; ++sweep)
      for (const auto& [k, i] : axes) {
        auto start = best.x;
        for (int s = 0; s < n; ++s) {
          auto at = start;
          at[k][i] = static_cast<double>(s) / (n - 1);
          consider(at);
        }
      }
  }
  best.optimistic_gain = bound;
  return best;
}

}  // namespace granevo::calibration
