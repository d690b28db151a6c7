#include "granevo/opt/selection.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "granevo/error.hpp"

namespace granevo::opt {

ReplicateStats replicate_stats(const std::vector<double>& values) {
  ReplicateStats s;
  s.n = static_cast<int>(values.size());
  if (s.n == 0) return s;
  s.mean = std::accumulate(values.begin(), values.end(), 0.0) / s.n;
  if (s.n > 1) {
    double ss = 0.0;
    for (double v : values) ss += (v - s.mean) * (v - s.mean);
    s.sd = std::sqrt(ss / (s.n - 1));
  }
  return s;
}

double pooled_noise_sd(const std::vector<std::vector<double>>& values) {
  double ss = 0.0;
  long dof = 0;
  for (const auto& v : values) {
    if (v.size() < 2) continue;
    const ReplicateStats s = replicate_stats(v);
    ss += s.sd * s.sd * (s.n - 1);
    dof += s.n - 1;
  }
  return dof > 0 ? std::sqrt(ss / static_cast<double>(dof)) : 0.0;
}

std::vector<int> racing_candidates(const std::vector<std::vector<double>>& values, int mu, double noise_sd,
                                   const RacingOptions& options) {
  const int lambda = static_cast<int>(values.size());
  if (mu < 1 || mu >= lambda)
    throw InputError("racing.mu", "must be in [1, " + std::to_string(lambda - 1) + "] for " + std::to_string(lambda) +
                                      " candidates", std::to_string(mu));
  std::vector<int> alive;
  std::vector<double> mean(lambda, std::numeric_limits<double>::infinity());
  for (int i = 0; i < lambda; ++i)
    if (!values[i].empty()) {
      mean[i] = replicate_stats(values[i]).mean;
      alive.push_back(i);
    }
  if (!(noise_sd > 0.0) || static_cast<int>(alive.size()) <= mu) return {};
  std::vector<int> order = alive;
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return mean[a] < mean[b]; });
  const double boundary = 0.5 * (mean[order[mu - 1]] + mean[order[mu]]);
  std::vector<int> out;
  for (int i : alive) {
    const int n = static_cast<int>(values[i].size());
    if (n >= options.max_replicates) continue;
    const double half = options.confidence_z * noise_sd / std::sqrt(static_cast<double>(n));
    if (std::abs(mean[i] - boundary) < half) out.push_back(i);
  }
  return out;
}

double normal_cdf(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }

FinalRanking rank_final(const std::vector<std::vector<double>>& values) {
  FinalRanking r;
  const int k = static_cast<int>(values.size());
  r.means.assign(k, std::numeric_limits<double>::infinity());
  r.stderrs.assign(k, std::numeric_limits<double>::quiet_NaN());
  r.pooled_sd = pooled_noise_sd(values);
  for (int i = 0; i < k; ++i) {
    if (values[i].empty()) continue;
    r.means[i] = replicate_stats(values[i]).mean;
    r.stderrs[i] = r.pooled_sd / std::sqrt(static_cast<double>(values[i].size()));
    r.order.push_back(i);
  }
  std::stable_sort(r.order.begin(), r.order.end(), [&](int a, int b) { return r.means[a] < r.means[b]; });
  if (r.order.empty()) return r;
  r.winner = r.order[0];
  if (r.order.size() < 2) return r;
  r.runner_up = r.order[1];
  const double se = std::hypot(r.stderrs[r.winner], r.stderrs[r.runner_up]);
  const double gap = r.means[r.runner_up] - r.means[r.winner];
  r.probability_winner_better = se > 0.0 ? normal_cdf(gap / se) : (gap > 0.0 ? 1.0 : 0.5);
  r.probability_winner_better_shrunk = r.probability_winner_better;
  const int m = static_cast<int>(r.order.size());
  if (m >= 3) {
    double grand = 0.0, se2 = 0.0;
    for (int i : r.order) {
      grand += r.means[i] / m;
      se2 += r.stderrs[i] * r.stderrs[i] / m;
    }
    double spread = 0.0;
    for (int i : r.order) spread += (r.means[i] - grand) * (r.means[i] - grand) / (m - 1);
    const double tau2 = std::max(0.0, spread - se2);
    r.tau = std::sqrt(tau2);
    auto posterior = [&](int i, double& mean, double& var) {
      const double s2 = r.stderrs[i] * r.stderrs[i];
      const double b = tau2 + s2 > 0.0 ? tau2 / (tau2 + s2) : 0.0;
      mean = grand + b * (r.means[i] - grand);
      var = b * s2;
    };
    double mw = 0, vw = 0, mr = 0, vr = 0;
    posterior(r.winner, mw, vw);
    posterior(r.runner_up, mr, vr);
    const double sp = std::sqrt(vw + vr);
    r.probability_winner_better_shrunk = sp > 0.0 ? normal_cdf((mr - mw) / sp) : 0.5;
  }
  return r;
}

}  // namespace granevo::opt
