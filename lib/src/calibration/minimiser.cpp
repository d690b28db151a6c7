#include "granevo/calibration/minimiser.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "granevo/error.hpp"
#include "granevo/opt/optimizer.hpp"

namespace granevo::calibration {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kGolden = 0.3819660112501051;  // 2 - golden ratio
}  // namespace

std::string to_string(MinimiserKind k) {
  switch (k) {
    case MinimiserKind::Auto: return "auto";
    case MinimiserKind::Cmaes: return "cmaes";
    case MinimiserKind::Line: return "line";
  }
  return "auto";
}

MinimiserKind parse_minimiser_kind(const std::string& name, const std::string& where) {
  if (name == "auto") return MinimiserKind::Auto;
  if (name == "cmaes") return MinimiserKind::Cmaes;
  if (name == "line") return MinimiserKind::Line;
  throw InputError(where, "must be auto, cmaes or line", "'" + name + "'");
}

void MinimiserOptions::validate() const {
  if (!(sigma0 > 0.0 && sigma0 <= 1.0)) throw InputError("minimiser.sigma0", "must be in (0, 1]", to_message(sigma0));
  if (lambda < 0 || lambda == 1) throw InputError("minimiser.lambda", "must be 0 (default) or >= 2", std::to_string(lambda));
  if (!(box_penalty >= 0.0) || !std::isfinite(box_penalty))
    throw InputError("minimiser.box_penalty", "must be finite and >= 0", to_message(box_penalty));
  if (grid_points < 2 || grid_points > 1000)
    throw InputError("minimiser.grid_points", "must be in [2, 1000]", std::to_string(grid_points));
  if (!(tolerance > 0.0 && tolerance < 1.0)) throw InputError("minimiser.tolerance", "must be in (0, 1)", to_message(tolerance));
}

MinimiserResult line_search(const BatchObjective& objective, const std::vector<double>& x0, int budget,
                            const MinimiserOptions& options) {
  options.validate();
  if (x0.size() != 1) throw InputError("line search", "works on one parameter", std::to_string(x0.size()) + " parameters");
  if (budget < 1) throw InputError("line search budget", "must be >= 1", std::to_string(budget));
  std::map<double, double> seen;  // x -> value
  MinimiserResult r;
  auto run = [&](std::vector<double> points) {
    std::vector<std::vector<double>> xs;
    for (double x : points) {
      x = std::clamp(x, 0.0, 1.0);
      if (seen.count(x) || static_cast<int>(xs.size()) + r.evaluations >= budget) continue;
      bool dup = false;
      for (const auto& y : xs) dup = dup || y[0] == x;
      if (!dup) xs.push_back({x});
    }
    if (xs.empty()) return false;
    const std::vector<double> f = objective(xs);
    for (std::size_t i = 0; i < xs.size(); ++i) seen[xs[i][0]] = i < f.size() && !std::isnan(f[i]) ? f[i] : kInf;
    r.evaluations += static_cast<int>(xs.size());
    return true;
  };
  std::vector<double> first;
  const int m = std::min(options.grid_points, budget);
  if (options.include_start && budget > m) first.push_back(std::clamp(x0[0], 0.0, 1.0));
  for (int i = 0; i < m; ++i) first.push_back(m == 1 ? 0.5 : static_cast<double>(i) / (m - 1));
  run(first);
  while (r.evaluations < budget) {
    auto best = std::min_element(seen.begin(), seen.end(), [](const auto& a, const auto& b) { return a.second < b.second; });
    const double xb = best->first;
    const double left = best == seen.begin() ? xb : std::prev(best)->first;
    const double right = std::next(best) == seen.end() ? xb : std::next(best)->first;
    const double gl = xb - left, gr = right - xb;
    if (std::max(gl, gr) < options.tolerance) break;
    double x = gr >= gl ? xb + kGolden * gr : xb - kGolden * gl;
    // A parabola through the best point and its neighbours, when they bracket it and its
    // vertex falls well inside the bracket, away from the points already evaluated (Brent's
    // safeguard): one step there is worth several golden-section steps on a smooth valley.
    if (gl > 0 && gr > 0 && std::isfinite(seen[left]) && std::isfinite(seen[right])) {
      const double fa = seen[left], fb = best->second, fc = seen[right];
      const double p = (xb - left) * (xb - left) * (fb - fc) - (xb - right) * (xb - right) * (fb - fa);
      const double q = (xb - left) * (fb - fc) - (xb - right) * (fb - fa);
      if (q != 0.0) {
        const double v = xb - 0.5 * p / q;
        const double margin = std::max(0.5 * options.tolerance, 0.1 * std::min(gl, gr));
        if (v > left + margin && v < right - margin && std::abs(v - xb) > margin) x = v;
      }
    }
    if (!run({x})) break;
  }
  auto best = std::min_element(seen.begin(), seen.end(), [](const auto& a, const auto& b) { return a.second < b.second; });
  r.best_x = {best->first};
  r.best_value = best->second;
  return r;
}

MinimiserResult cmaes_search(const BatchObjective& objective, const std::vector<double>& x0, int budget,
                             const MinimiserOptions& options) {
  options.validate();
  if (x0.empty()) throw InputError("CMA-ES start", "needs at least one parameter", "none");
  if (budget < 1) throw InputError("CMA-ES budget", "must be >= 1", std::to_string(budget));
  const BatchObjective penalised = with_box_penalty(objective, options.box_penalty);
  opt::Options o;
  o.algorithm = opt::Algorithm::Cmaes;
  o.sigma0 = options.sigma0;
  o.lambda = options.lambda;
  o.seed = options.seed;
  o.stop.max_evaluations = budget;
  o.record_history = false;
  Eigen::VectorXd start(static_cast<Eigen::Index>(x0.size()));
  for (std::size_t i = 0; i < x0.size(); ++i) start[static_cast<Eigen::Index>(i)] = x0[i];
  auto es = opt::make_optimizer(o, start);
  MinimiserResult r;
  r.best_value = kInf;
  while (!es->done() && r.evaluations < budget) {
    const std::vector<Eigen::VectorXd> asked = es->ask();
    if (asked.empty()) break;
    const std::size_t room = static_cast<std::size_t>(budget - r.evaluations);
    std::vector<std::vector<double>> xs;
    for (std::size_t i = 0; i < asked.size() && i < room; ++i) xs.emplace_back(asked[i].data(), asked[i].data() + asked[i].size());
    std::vector<double> f = penalised(xs);
    r.evaluations += static_cast<int>(xs.size());
    for (std::size_t i = 0; i < xs.size() && i < f.size(); ++i) {
      if (std::isnan(f[i])) f[i] = kInf;
      if (f[i] < r.best_value) {
        r.best_value = f[i];
        r.best_x = xs[i];
      }
    }
    if (xs.size() < asked.size()) break;  // budget spent inside a generation
    es->tell(asked, f);
  }
  if (r.best_x.empty()) r.best_x = x0;
  for (auto& v : r.best_x) v = std::clamp(v, 0.0, 1.0);
  return r;
}

Minimiser make_minimiser(const MinimiserOptions& options) {
  options.validate();
  return [options](const BatchObjective& objective, const std::vector<double>& x0, int budget) {
    const bool line = options.kind == MinimiserKind::Line || (options.kind == MinimiserKind::Auto && x0.size() == 1);
    if (line && x0.size() != 1)
      throw InputError("minimiser", "line works on one parameter; use cmaes or auto", std::to_string(x0.size()) + " parameters");
    return line ? line_search(objective, x0, budget, options) : cmaes_search(objective, x0, budget, options);
  };
}

}  // namespace granevo::calibration
