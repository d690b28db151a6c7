#include "granevo/opt/cmaes.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <numeric>

#include "granevo/error.hpp"
#include "granevo/opt/rng.hpp"
#include "json_util.hpp"
#include "ledger.hpp"

namespace granevo::opt {
namespace {

using detail::integer_from_json;
using detail::matrix_from_json;
using detail::matrix_to_json;
using detail::member;
using detail::number_from_json;
using detail::number_to_json;
using detail::vector_from_json;
using detail::vector_to_json;
using nlohmann::json;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr std::size_t kStagnationMemory = 20000;  // generations kept for the stagnation test

/// Indices sorting the values ascending; ties keep index order (deterministic).
std::vector<int> argsort(const std::vector<double>& f) {
  std::vector<int> idx(f.size());
  std::iota(idx.begin(), idx.end(), 0);
  std::stable_sort(idx.begin(), idx.end(), [&](int a, int b) { return f[a] < f[b]; });
  return idx;
}

/// Percentile as in Hansen's codes: linear interpolation at position p n / 100 - 0.5.
double percentile(std::vector<double> data, double p) {
  std::sort(data.begin(), data.end());
  const double n = static_cast<double>(data.size());
  const double fi = p * n / 100.0 - 0.5;
  if (fi <= 0.0) return data.front();
  if (fi >= n - 1.0) return data.back();
  const auto i = static_cast<std::size_t>(fi);
  return (static_cast<double>(i) + 1.0 - fi) * data[i] + (fi - static_cast<double>(i)) * data[i + 1];
}

/// The UH-CMA-ES rank-change measure s (Hansen et al. 2009, eqs. 4-5): the first `reev` of the
/// lambda values were re-evaluated, giving f_re. Both lists are ranked together (2 lambda
/// values); each re-evaluated pair's rank change, beyond the theta-percentile of the changes
/// expected from uniformly random ranks, adds to s. s > 0 means the noise changes rankings.
double rank_change_measure(const std::vector<double>& f, const std::vector<double>& f_re, int lambda, double theta) {
  const int reev = static_cast<int>(f_re.size());
  std::vector<double> all(2 * static_cast<std::size_t>(lambda));
  for (int i = 0; i < lambda; ++i) {
    all[i] = f[i];
    all[lambda + i] = i < reev ? f_re[i] : f[i];
  }
  const std::vector<int> order = argsort(all);
  std::vector<int> rank(all.size());
  for (std::size_t r = 0; r < order.size(); ++r) rank[order[r]] = static_cast<int>(r);
  const auto limit = [&](int r_one_based) {
    std::vector<double> d;
    d.reserve(2 * static_cast<std::size_t>(lambda) - 1);
    for (int r = 1; r <= 2 * lambda - 1; ++r) d.push_back(std::abs(r - r_one_based));
    return percentile(std::move(d), theta * 50.0);
  };
  double s = 0.0;
  for (int i = 0; i < reev; ++i) {
    const int r_old = rank[i], r_new = rank[lambda + i];
    const double delta = std::abs(r_old - r_new) - 1.0;
    const int rank_old = r_old + 1 - (r_old > r_new ? 1 : 0);
    const int rank_new = r_new + 1 - (r_new > r_old ? 1 : 0);
    s += 2.0 * delta - limit(rank_new) - limit(rank_old);
  }
  return s / reev;
}

json deque_to_json(const std::deque<double>& d) {
  json a = json::array();
  for (double v : d) a.push_back(number_to_json(v));
  return a;
}

std::deque<double> deque_from_json(const json& j, const std::string& where) {
  const auto v = detail::doubles_from_json(j, where);
  return {v.begin(), v.end()};
}

double range_of(const std::deque<double>& d) {
  const auto [lo, hi] = std::minmax_element(d.begin(), d.end());
  return *hi - *lo;
}

}  // namespace

CmaParameters CmaParameters::compute(int n, int lambda, Variant variant) {
  CmaParameters p;
  p.n = n;
  p.lambda = lambda;
  p.mu = lambda / 2;
  const double N = n;
  std::vector<double> raw(lambda);
  for (int i = 0; i < lambda; ++i) raw[i] = std::log((lambda + 1) / 2.0) - std::log(i + 1.0);
  double sum_pos = 0, sum_pos2 = 0, sum_neg = 0, sum_neg2 = 0;
  for (int i = 0; i < lambda; ++i) {
    if (i < p.mu) {
      sum_pos += raw[i];
      sum_pos2 += raw[i] * raw[i];
    } else if (raw[i] < 0) {
      sum_neg += raw[i];
      sum_neg2 += raw[i] * raw[i];
    }
  }
  p.mu_eff = sum_pos * sum_pos / sum_pos2;
  p.mu_eff_minus = sum_neg2 > 0 ? sum_neg * sum_neg / sum_neg2 : 0.0;

  constexpr double alpha_cov = 2.0;
  p.c_1 = variant == Variant::RankMu ? 0.0 : alpha_cov / ((N + 1.3) * (N + 1.3) + p.mu_eff);
  p.c_mu = std::min(1.0 - p.c_1, alpha_cov * (0.25 + p.mu_eff + 1.0 / p.mu_eff - 2.0) /
                                     ((N + 2.0) * (N + 2.0) + alpha_cov * p.mu_eff / 2.0));

  p.weights.assign(lambda, 0.0);
  for (int i = 0; i < p.mu; ++i) p.weights[i] = raw[i] / sum_pos;
  if (variant == Variant::Active && sum_neg < 0) {
    const double alpha_mu_minus = 1.0 + p.c_1 / p.c_mu;
    const double alpha_mueff_minus = 1.0 + 2.0 * p.mu_eff_minus / (p.mu_eff + 2.0);
    const double alpha_posdef_minus = (1.0 - p.c_1 - p.c_mu) / (N * p.c_mu);
    const double scale = std::min({alpha_mu_minus, alpha_mueff_minus, alpha_posdef_minus}) / -sum_neg;
    for (int i = p.mu; i < lambda; ++i)
      if (raw[i] < 0) p.weights[i] = raw[i] * scale;
  }

  p.c_sigma = (p.mu_eff + 2.0) / (N + p.mu_eff + 5.0);
  p.d_sigma = 1.0 + 2.0 * std::max(0.0, std::sqrt((p.mu_eff - 1.0) / (N + 1.0)) - 1.0) + p.c_sigma;
  p.c_c = (4.0 + p.mu_eff / N) / (N + 4.0 + 2.0 * p.mu_eff / N);
  p.c_m = 1.0;
  p.chi_n = std::sqrt(N) * (1.0 - 1.0 / (4.0 * N) + 1.0 / (21.0 * N * N));
  p.eigen_interval = std::max(1L, static_cast<long>(std::floor(1.0 / (10.0 * N * (p.c_1 + p.c_mu)))));
  return p;
}

struct CmaEs::Impl {
  Options opt;
  int n = 0;
  Eigen::VectorXd x0;
  Rng rng;
  detail::Ledger ledger;
  int lambda0 = 0;

  // Restart bookkeeping.
  int run = 0;
  int large_runs = 0;
  long budget_small = 0, budget_large = 0;
  long run_max_generations = 0;

  // The current run.
  CmaParameters p;
  Eigen::VectorXd m, pc, ps, D;
  Eigen::MatrixXd C, B;
  double sigma = 0, run_sigma0 = 0;
  long g = 0, eigen_g = 0;
  double run_best_f = kInf;
  std::deque<double> best_hist, stag_best, stag_median;
  double noise_s = 0;
  double noise_lambda_scale = 1.0;
  int pending_reev = 0;

  Impl(const Options& o, const Eigen::VectorXd& start) : opt(o), n(static_cast<int>(start.size())), x0(start), rng(o.seed) {
    ledger.n = n;
    lambda0 = opt.lambda > 0 ? opt.lambda : default_lambda(n);
  }

  [[nodiscard]] std::string regime() const { return ledger.runs.empty() ? "initial" : ledger.runs.back().regime; }

  Eigen::VectorXd run_start_point() {
    if (run == 0 || opt.restarts.start == RestartStart::X0) return x0;
    Eigen::VectorXd s(n);
    for (int i = 0; i < n; ++i) s[i] = rng.uniform(detail::box_at(opt.lower, i), detail::box_at(opt.upper, i));
    return s;
  }

  void start_run(const std::string& regime_name, int lambda, double sigma0, long max_generations) {
    p = CmaParameters::compute(n, lambda, opt.variant);
    m = run_start_point();
    sigma = run_sigma0 = sigma0;
    C = B = Eigen::MatrixXd::Identity(n, n);
    D = Eigen::VectorXd::Ones(n);
    pc = ps = Eigen::VectorXd::Zero(n);
    g = eigen_g = 0;
    run_best_f = kInf;
    best_hist.clear();
    stag_best.clear();
    stag_median.clear();
    noise_s = 0;
    noise_lambda_scale = 1.0;
    run_max_generations = max_generations;
    RunRecord rec;
    rec.index = run;
    rec.regime = regime_name;
    rec.lambda = lambda;
    rec.sigma0 = sigma0;
    rec.start = m;
    rec.first_evaluation = ledger.evaluations;
    rec.best_f = kInf;
    ledger.runs.push_back(rec);
  }

  void decompose() {
    C = (0.5 * (C + C.transpose())).eval();
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(C);
    Eigen::VectorXd ev = es.eigenvalues();
    B = es.eigenvectors();
    const double floor = std::max(ev.maxCoeff(), std::numeric_limits<double>::min()) * 1e-20;
    if (ev.minCoeff() < floor) {  // lost positive definiteness (rounding): clamp, rebuild C
      ev = ev.cwiseMax(floor);
      C = B * ev.asDiagonal() * B.transpose();
    }
    if (opt.cap_condition) {
      // Add delta I so that (max + delta) / (min + delta) = K exactly; B is unchanged.
      const double K = opt.stop.max_condition, hi = ev.maxCoeff(), lo = ev.minCoeff();
      if (hi > K * lo) {
        const double delta = (hi - K * lo) / (K - 1.0);
        C.diagonal().array() += delta;
        ev.array() += delta;
      }
    }
    D = ev.cwiseSqrt();
    eigen_g = g;
  }

  /// C^(-1/2) v = B D^(-1) B^T v from the last decomposition.
  [[nodiscard]] Eigen::VectorXd inverse_sqrt_times(const Eigen::VectorXd& v) const {
    return B * (B.transpose() * v).cwiseQuotient(D);
  }

  std::vector<Eigen::VectorXd> ask() {
    if (ledger.termination != Termination::None) return {};
    if (!ledger.pending.empty()) return ledger.pending;
    std::vector<Eigen::VectorXd> xs;
    xs.reserve(static_cast<std::size_t>(p.lambda));
    for (int k = 0; k < p.lambda; ++k) {
      if (opt.mirrored && k % 2 == 1) {
        xs.push_back(2.0 * m - xs.back());  // the mirror of the previous candidate through the mean
        continue;
      }
      const Eigen::VectorXd z = rng.normal_vector(n);
      xs.push_back(m + sigma * (B * D.cwiseProduct(z)));
    }
    int reev = 0;
    if (opt.noise.enabled) {
      const double expected = opt.noise.reevaluation_ratio > 0 ? opt.noise.reevaluation_ratio * p.lambda
                                                               : std::max(0.1 * p.lambda, 2.0);
      const double whole = std::floor(expected);
      reev = static_cast<int>(whole) + (rng.uniform() < expected - whole ? 1 : 0);
      reev = std::min(reev, p.lambda);
      for (int i = 0; i < reev; ++i) {
        if (opt.noise.epsilon > 0) {
          const Eigen::VectorXd z = rng.normal_vector(n);
          xs.push_back(xs[i] + opt.noise.epsilon * sigma * (B * D.cwiseProduct(z)));
        } else {
          xs.push_back(xs[i]);
        }
      }
    }
    ledger.pending = xs;
    pending_reev = reev;
    return xs;
  }

  void tell(const std::vector<Eigen::VectorXd>& xs, const std::vector<double>& f) {
    ledger.check_tell(xs, f);
    ledger.count(xs, f);
    const int lam = p.lambda;
    const int reev = pending_reev;
    pending_reev = 0;

    // Ranking values: a re-evaluated candidate is ranked by the mean of its two values.
    std::vector<double> fsel(f.begin(), f.begin() + lam);
    std::vector<double> f_re(f.begin() + lam, f.begin() + lam + reev);
    for (int i = 0; i < reev; ++i) fsel[i] = 0.5 * (f[i] + f_re[i]);
    for (double v : f) run_best_f = std::min(run_best_f, v);
    const std::vector<int> order = argsort(fsel);

    Eigen::MatrixXd Y(n, lam);
    for (int k = 0; k < lam; ++k) Y.col(k) = (xs[k] - m) / sigma;
    Eigen::VectorXd y_w = Eigen::VectorXd::Zero(n);
    for (int i = 0; i < p.mu; ++i) y_w += p.weights[i] * Y.col(order[i]);

    m += p.c_m * sigma * y_w;
    ps = (1.0 - p.c_sigma) * ps + std::sqrt(p.c_sigma * (2.0 - p.c_sigma) * p.mu_eff) * inverse_sqrt_times(y_w);
    const double ps_norm = ps.norm();
    const bool h_sigma = ps_norm / std::sqrt(1.0 - std::pow(1.0 - p.c_sigma, 2.0 * static_cast<double>(g + 1))) <
                         (1.4 + 2.0 / (n + 1.0)) * p.chi_n;
    pc = (1.0 - p.c_c) * pc + (h_sigma ? std::sqrt(p.c_c * (2.0 - p.c_c) * p.mu_eff) : 0.0) * y_w;

    // Rank-mu term with the active weights' rescaling w_i * n / |C^-1/2 y_i|^2 for w_i < 0.
    Eigen::MatrixXd Ysel(n, lam);
    Eigen::VectorXd wsel(lam);
    int used = 0;
    double weight_sum = 0.0;
    for (int i = 0; i < lam; ++i) {
      const double w = p.weights[i];
      weight_sum += w;
      if (w == 0.0) continue;
      const auto y = Y.col(order[i]);
      double w_circ = w;
      if (w < 0.0) {
        const double q = inverse_sqrt_times(y).squaredNorm();
        w_circ = q > 0.0 ? w * n / q : 0.0;
      }
      Ysel.col(used) = y;
      wsel[used] = w_circ;
      ++used;
    }
    const auto Yu = Ysel.leftCols(used);
    const Eigen::MatrixXd rank_mu = Yu * wsel.head(used).asDiagonal() * Yu.transpose();
    const double delta_h = (1.0 - (h_sigma ? 1.0 : 0.0)) * p.c_c * (2.0 - p.c_c);
    C = (1.0 + p.c_1 * delta_h - p.c_1 - p.c_mu * weight_sum) * C + p.c_1 * (pc * pc.transpose()) + p.c_mu * rank_mu;
    sigma *= std::exp(p.c_sigma / p.d_sigma * (ps_norm / p.chi_n - 1.0));

    // Flat fitness: a quarter of the population equal to the best -> widen the search.
    const int k_flat = std::min(lam - 1, static_cast<int>(std::ceil(0.1 + lam / 4.0)));
    if (fsel[order[0]] == fsel[order[k_flat]]) sigma *= std::exp(0.2 + p.c_sigma / p.d_sigma);

    if (reev > 0) treat_noise(rank_change_measure(std::vector<double>(f.begin(), f.begin() + lam), f_re, lam,
                                                  opt.noise.theta));
    ++g;

    const bool finite = std::isfinite(sigma) && m.allFinite() && C.allFinite() && sigma > 0.0;
    if (finite && g - eigen_g >= p.eigen_interval) decompose();

    best_hist.push_back(fsel[order[0]]);
    while (static_cast<long>(best_hist.size()) > history_length()) best_hist.pop_front();
    stag_best.push_back(fsel[order[0]]);
    stag_median.push_back(detail::median(fsel));
    while (stag_best.size() > kStagnationMemory) {
      stag_best.pop_front();
      stag_median.pop_front();
    }
    if (opt.record_history) {
      GenerationRecord r;
      r.generation = ledger.generations;
      r.run = run;
      r.evaluations = ledger.evaluations;
      r.best_f = *std::min_element(f.begin(), f.end());
      r.median_f = detail::median(f);
      r.best_so_far = ledger.best_f;
      r.sigma = sigma;
      r.lambda = static_cast<int>(f.size());
      r.axis_ratio = D.maxCoeff() / D.minCoeff();
      r.noise_level = opt.noise.enabled ? noise_s : std::numeric_limits<double>::quiet_NaN();
      ledger.history.push_back(r);
    }

    if (!finite) {
      end_run(Termination::NumericalError, "numerical-error: the distribution became non-finite or degenerate");
      return;
    }
    if (ledger.check_global(opt.stop)) {
      close_run_record(ledger.termination);
      return;
    }
    std::string why;
    const Termination local = local_termination(fsel, why);
    if (local != Termination::None) end_run(local, why);
  }

  void treat_noise(double s) {
    const NoiseOptions& o = opt.noise;
    noise_s = (1.0 - o.cs) * noise_s + o.cs * s;
    const double alpha_default = 1.0 + 2.0 / (n + 10.0);
    if (o.treatment == NoiseTreatment::Sigma) {
      if (noise_s > 0.0) sigma *= o.alpha_sigma > 0 ? o.alpha_sigma : alpha_default;
      return;
    }
    const double alpha = o.alpha_lambda > 0 ? o.alpha_lambda : alpha_default;
    noise_lambda_scale *= noise_s > 0.0 ? alpha : std::pow(alpha, -0.25);
    noise_lambda_scale = std::clamp(noise_lambda_scale, 1.0, o.max_lambda_factor);
    const int lambda = std::max(2, static_cast<int>(std::llround(ledger.runs.back().lambda * noise_lambda_scale)));
    if (lambda != p.lambda) p = CmaParameters::compute(n, lambda, opt.variant);
  }

  [[nodiscard]] long history_length() const {
    return 10 + static_cast<long>(std::ceil(30.0 * n / p.lambda));
  }

  Termination local_termination(const std::vector<double>& fsel, std::string& why) const {
    const StopOptions& s = opt.stop;
    if (run_max_generations > 0 && g >= run_max_generations) {
      why = "run-budget: small-population run used its " + std::to_string(g) + " generations";
      return Termination::RunBudget;
    }
    if (g >= history_length()) {
      const auto [lo, hi] = std::minmax_element(fsel.begin(), fsel.end());
      if (range_of(best_hist) < s.tolfun && *hi - *lo < s.tolfun) {
        why = "tolfun: best values of the last " + std::to_string(history_length()) + " generations within " +
              to_message(s.tolfun);
        return Termination::TolFun;
      }
    }
    const double tolx = s.tolx > 0 ? s.tolx : 1e-12 * opt.sigma0;
    if ((sigma * C.diagonal().cwiseSqrt().array() < tolx).all() && (sigma * pc.array().abs() < tolx).all()) {
      why = "tolx: every coordinate's standard deviation below " + to_message(tolx);
      return Termination::TolX;
    }
    if (s.no_effect) {
      const int axis = static_cast<int>(g % n);
      if ((m + 0.1 * sigma * D[axis] * B.col(axis)).cwiseEqual(m).all()) {
        why = "no-effect-axis: a 0.1-sigma step along principal axis " + std::to_string(axis) + " leaves the mean unchanged";
        return Termination::NoEffectAxis;
      }
      for (int i = 0; i < n; ++i) {
        if (m[i] + 0.2 * sigma * std::sqrt(C(i, i)) == m[i]) {
          why = "no-effect-coord: a 0.2-sigma step in coordinate " + std::to_string(i) + " leaves the mean unchanged";
          return Termination::NoEffectCoord;
        }
      }
    }
    const double ratio = D.maxCoeff() / D.minCoeff();
    if (!opt.cap_condition && ratio * ratio > s.max_condition) {
      why = "condition-number: cond(C) = " + to_message(ratio * ratio) + " > " + to_message(s.max_condition);
      return Termination::ConditionNumber;
    }
    if (sigma * D.maxCoeff() > s.tolxup * run_sigma0) {
      why = "tolxup: sigma * max(D) = " + to_message(sigma * D.maxCoeff()) + " grew more than " + to_message(s.tolxup) +
            " times sigma0";
      return Termination::TolXUp;
    }
    if (s.stagnation) {
      const long min_len = 120 + static_cast<long>(std::ceil(30.0 * n / p.lambda));
      const long stored = static_cast<long>(stag_best.size());
      if (g >= min_len && stored >= min_len) {
        const long len = std::min(stored, std::max(min_len, g / 5));
        const long k = std::max(1L, static_cast<long>(0.3 * static_cast<double>(len)));
        const auto stagnant = [&](const std::deque<double>& h) {
          const auto begin = h.end() - len;
          const double first = detail::median({begin, begin + k});
          const double last = detail::median({h.end() - k, h.end()});
          return last >= first;
        };
        if (stagnant(stag_best) && stagnant(stag_median)) {
          why = "stagnation: median best and median values of the last " + std::to_string(len) +
                " generations no longer improve";
          return Termination::Stagnation;
        }
      }
    }
    return Termination::None;
  }

  void close_run_record(Termination t) {
    RunRecord& rec = ledger.runs.back();
    rec.termination = t;
    rec.evaluations = ledger.evaluations - rec.first_evaluation;
    rec.generations = g;
    rec.best_f = run_best_f;
  }

  void end_run(Termination t, const std::string& why) {
    close_run_record(t);
    const RunRecord& rec = ledger.runs.back();
    if (rec.regime == "large")
      budget_large += rec.evaluations;
    else
      budget_small += rec.evaluations;
    if (opt.restarts.strategy == RestartStrategy::None) {
      ledger.finish(t, why);
      return;
    }
    if (large_runs >= opt.restarts.max_restarts) {
      ledger.finish(Termination::RestartsExhausted,
                    "restarts-exhausted: run " + std::to_string(run) + " ended (" + why + ") after " +
                        std::to_string(large_runs) + " restarts with a larger population (max_restarts " +
                        std::to_string(opt.restarts.max_restarts) + ")");
      return;
    }
    ++run;
    if (opt.restarts.strategy == RestartStrategy::Bipop && budget_small < std::max(1L, budget_large)) {
      // Hansen 2009: lambda_s = lambda_0 (lambda_large / (2 lambda_0))^(U^2), sigma_s = sigma0 10^(-2U),
      // evaluations limited to half those of the large regime (as in Hansen's pycma).
      const double u_sigma = rng.uniform(), u_lambda = rng.uniform();
      const double sigma_s = opt.sigma0 * std::pow(10.0, -2.0 * u_sigma);
      const double growth = std::pow(opt.restarts.lambda_factor, large_runs);
      const int lambda_s = std::max(2, static_cast<int>(std::floor(lambda0 * std::pow(growth, u_lambda * u_lambda))));
      const long gens = std::max(1L, static_cast<long>(0.5 * static_cast<double>(budget_large) / lambda_s));
      start_run("small", lambda_s, sigma_s, gens);
    } else {
      ++large_runs;
      const auto lambda_l =
          static_cast<int>(std::llround(lambda0 * std::pow(opt.restarts.lambda_factor, large_runs)));
      start_run("large", std::max(2, lambda_l), opt.sigma0, 0);
    }
  }

  [[nodiscard]] std::string algorithm_name() const {
    std::string s = "cmaes (" + to_string(opt.variant);
    if (opt.restarts.strategy != RestartStrategy::None) s += ", " + to_string(opt.restarts.strategy);
    if (opt.noise.enabled) s += ", noise handling";
    if (opt.mirrored) s += ", mirrored";
    return s + ")";
  }

  [[nodiscard]] Summary summary() const {
    Summary s;
    s.algorithm = algorithm_name();
    s.termination = ledger.termination;
    s.message = ledger.termination == Termination::None ? "running" : ledger.message;
    s.best_x = ledger.best_x;
    s.best_f = ledger.best_f;
    s.mean = m;
    s.sigma = sigma;
    s.evaluations = ledger.evaluations;
    s.generations = ledger.generations;
    s.restarts = run;
    s.runs = ledger.runs;
    if (ledger.termination == Termination::None && !s.runs.empty()) {
      RunRecord& rec = s.runs.back();
      rec.evaluations = ledger.evaluations - rec.first_evaluation;
      rec.generations = g;
      rec.best_f = run_best_f;
    }
    s.history = ledger.history;
    return s;
  }

  [[nodiscard]] json state() const {
    json j = detail::state_header("cmaes", opt, x0);
    j["rng"] = rng.state();
    j["ledger"] = ledger.to_json();
    j["cmaes"] = {{"lambda0", lambda0},
                  {"run", run},
                  {"large_runs", large_runs},
                  {"budget_small", budget_small},
                  {"budget_large", budget_large},
                  {"run_max_generations", run_max_generations},
                  {"lambda", p.lambda},
                  {"mean", vector_to_json(m)},
                  {"sigma", number_to_json(sigma)},
                  {"run_sigma0", number_to_json(run_sigma0)},
                  {"C", matrix_to_json(C)},
                  {"B", matrix_to_json(B)},
                  {"D", vector_to_json(D)},
                  {"pc", vector_to_json(pc)},
                  {"ps", vector_to_json(ps)},
                  {"g", g},
                  {"eigen_g", eigen_g},
                  {"run_best_f", number_to_json(run_best_f)},
                  {"best_hist", deque_to_json(best_hist)},
                  {"stag_best", deque_to_json(stag_best)},
                  {"stag_median", deque_to_json(stag_median)},
                  {"noise_s", number_to_json(noise_s)},
                  {"noise_lambda_scale", number_to_json(noise_lambda_scale)},
                  {"pending_reev", pending_reev}};
    return j;
  }

  static std::unique_ptr<Impl> from_state(const json& state) {
    Options o;
    Eigen::VectorXd start;
    detail::read_state_header(state, "cmaes", o, start);
    auto impl = std::make_unique<Impl>(o, start);
    const int n = impl->n;
    impl->rng = Rng::from_state(member(state, "rng", "state"), "state.rng");
    impl->ledger = detail::Ledger::from_json(member(state, "ledger", "state"), "state.ledger", n);
    const std::string w = "state.cmaes";
    const json& c = member(state, "cmaes", "state");
    const auto integer = [&](const char* key) { return integer_from_json(member(c, key, w), w + "." + key); };
    const auto number = [&](const char* key) { return number_from_json(member(c, key, w), w + "." + key); };
    const auto vec = [&](const char* key) { return vector_from_json(member(c, key, w), w + "." + key, n); };
    const auto mat = [&](const char* key) { return matrix_from_json(member(c, key, w), w + "." + key, n, n); };
    impl->lambda0 = static_cast<int>(integer("lambda0"));
    impl->run = static_cast<int>(integer("run"));
    impl->large_runs = static_cast<int>(integer("large_runs"));
    impl->budget_small = integer("budget_small");
    impl->budget_large = integer("budget_large");
    impl->run_max_generations = integer("run_max_generations");
    const auto lambda = static_cast<int>(integer("lambda"));
    if (lambda < 2) throw InputError(w + ".lambda", "must be >= 2", std::to_string(lambda));
    impl->p = CmaParameters::compute(n, lambda, o.variant);
    impl->m = vec("mean");
    impl->sigma = number("sigma");
    impl->run_sigma0 = number("run_sigma0");
    impl->C = mat("C");
    impl->B = mat("B");
    impl->D = vec("D");
    impl->pc = vec("pc");
    impl->ps = vec("ps");
    impl->g = integer("g");
    impl->eigen_g = integer("eigen_g");
    impl->run_best_f = number("run_best_f");
    impl->best_hist = deque_from_json(member(c, "best_hist", w), w + ".best_hist");
    impl->stag_best = deque_from_json(member(c, "stag_best", w), w + ".stag_best");
    impl->stag_median = deque_from_json(member(c, "stag_median", w), w + ".stag_median");
    impl->noise_s = number("noise_s");
    impl->noise_lambda_scale = number("noise_lambda_scale");
    impl->pending_reev = static_cast<int>(integer("pending_reev"));
    const auto batch = static_cast<int>(impl->ledger.pending.size());
    if (batch != 0 && batch != lambda + impl->pending_reev)
      throw InputError("state.ledger.pending", "must hold lambda + pending_reev = " +
                                                   std::to_string(lambda + impl->pending_reev) + " candidates",
                       std::to_string(batch));
    if (impl->ledger.runs.empty()) throw InputError("state.ledger.runs", "must hold the current run", "an empty list");
    return impl;
  }
};

CmaEs::CmaEs(const Options& options, const Eigen::VectorXd& x0) {
  detail::check_start(options, x0);
  if (options.algorithm != Algorithm::Cmaes)
    throw InputError("optimizer.algorithm", "must be cmaes for CmaEs", "'" + to_string(options.algorithm) + "'");
  impl_ = std::make_unique<Impl>(options, x0);
  impl_->start_run("initial", impl_->lambda0, options.sigma0, 0);
}

CmaEs::CmaEs(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
CmaEs::~CmaEs() = default;
CmaEs::CmaEs(CmaEs&&) noexcept = default;
CmaEs& CmaEs::operator=(CmaEs&&) noexcept = default;

CmaEs CmaEs::from_state(const nlohmann::json& state) { return CmaEs(Impl::from_state(state)); }

std::vector<Eigen::VectorXd> CmaEs::ask() { return impl_->ask(); }
void CmaEs::tell(const std::vector<Eigen::VectorXd>& xs, const std::vector<double>& f) { impl_->tell(xs, f); }
bool CmaEs::done() const { return impl_->ledger.termination != Termination::None; }
Summary CmaEs::summary() const { return impl_->summary(); }
nlohmann::json CmaEs::state() const { return impl_->state(); }
int CmaEs::dimension() const { return impl_->n; }
const Options& CmaEs::options() const { return impl_->opt; }
long CmaEs::evaluations() const { return impl_->ledger.evaluations; }
double CmaEs::best_f() const { return impl_->ledger.best_f; }
Eigen::VectorXd CmaEs::best_x() const { return impl_->ledger.best_x; }
const CmaParameters& CmaEs::parameters() const { return impl_->p; }
const Eigen::VectorXd& CmaEs::mean() const { return impl_->m; }
double CmaEs::sigma() const { return impl_->sigma; }
const Eigen::MatrixXd& CmaEs::covariance() const { return impl_->C; }
int CmaEs::run() const { return impl_->run; }
double CmaEs::noise_level() const { return impl_->noise_s; }

}  // namespace granevo::opt
