#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <numeric>

#include "granevo/error.hpp"
#include <Eigen/Eigenvalues>

#include "granevo/opt/cmaes.hpp"
#include "granevo/opt/rng.hpp"
#include "granevo/opt/test_functions.hpp"

using namespace granevo::opt;

namespace {

/// The anchors.md setup: start uniform in [0,1]^N, sigma0 0.3, default lambda, target 1e-10.
Eigen::VectorXd uniform_start(int n, std::uint64_t seed) {
  Rng r(seed ^ 0x9E3779B97F4A7C15ULL);
  Eigen::VectorXd x(n);
  for (int i = 0; i < n; ++i) x[i] = r.uniform();
  return x;
}

long evaluations_to_target(const std::string& function, int n, Variant variant, std::uint64_t seed) {
  Options o;
  o.seed = seed;
  o.variant = variant;
  o.stop.target = 1e-10;
  o.stop.max_evaluations = 100000;
  o.record_history = false;
  const Summary s = minimize(test_function(function), uniform_start(n, seed), 0.3, o);
  return s.termination == Termination::TargetReached ? s.evaluations : -1;
}

double median_evaluations(const std::string& function, int n, Variant variant, int seeds) {
  std::vector<double> e;
  for (int s = 1; s <= seeds; ++s) {
    const long v = evaluations_to_target(function, n, variant, static_cast<std::uint64_t>(s));
    REQUIRE(v > 0);
    e.push_back(static_cast<double>(v));
  }
  std::sort(e.begin(), e.end());
  return e[e.size() / 2];
}

}  // namespace

TEST_CASE("cmaes: strategy parameters follow Hansen's tutorial at n = 10 and lambda = 10", "[unit]") {
  // Hand-computed from arXiv:1604.00772, Table 1 (w'_i = ln(11/2) - ln i).
  const CmaParameters p = CmaParameters::compute(10, 10, Variant::Full);
  const double mu_eff = 3.1672992814107026;  // (sum w'_1..5)^2 / sum w'^2_1..5
  CHECK(p.mu == 5);
  CHECK(p.mu_eff == Approx(mu_eff).epsilon(1e-13));
  CHECK(p.c_1 == Approx(2.0 / (11.3 * 11.3 + mu_eff)).epsilon(1e-13));
  CHECK(p.c_mu == Approx(2.0 * (0.25 + mu_eff + 1.0 / mu_eff - 2.0) / (144.0 + mu_eff)).epsilon(1e-13));
  CHECK(p.c_mu == Approx(0.023551).epsilon(1e-4));
  CHECK(p.c_sigma == Approx((mu_eff + 2.0) / (15.0 + mu_eff)).epsilon(1e-13));
  CHECK(p.d_sigma == Approx(1.0 + p.c_sigma).epsilon(1e-13));  // sqrt((mu_eff - 1) / 11) < 1
  CHECK(p.c_c == Approx((4.0 + mu_eff / 10.0) / (14.0 + 2.0 * mu_eff / 10.0)).epsilon(1e-13));
  CHECK(p.chi_n == Approx(std::sqrt(10.0) * (1 - 1 / 40.0 + 1 / 2100.0)).epsilon(1e-12));
  CHECK(std::accumulate(p.weights.begin(), p.weights.end(), 0.0) == Approx(1.0).epsilon(1e-14));
  CHECK(std::all_of(p.weights.begin() + 5, p.weights.end(), [](double w) { return w == 0.0; }));
  CHECK(std::is_sorted(p.weights.rbegin(), p.weights.rend()));
}

TEST_CASE("cmaes: active weights are normalised by the smallest of alpha_mu- alpha_mueff- alpha_posdef-", "[unit]") {
  const CmaParameters a = CmaParameters::compute(10, 10, Variant::Active);
  const CmaParameters f = CmaParameters::compute(10, 10, Variant::Full);
  CHECK(a.c_1 == f.c_1);
  CHECK(a.c_mu == f.c_mu);
  double positive = 0, negative = 0;
  for (double w : a.weights) (w > 0 ? positive : negative) += w;
  CHECK(positive == Approx(1.0));
  // For n = 10, lambda = 10: alpha_mu- = 1 + c1/cmu = 1.649 is the smallest of the three
  // (alpha_mueff- = 1 + 2 * 3.989 / 5.167 = 2.544, alpha_posdef- = (1 - c1 - cmu) / (n cmu) = 4.08).
  CHECK(negative == Approx(-(1.0 + a.c_1 / a.c_mu)).epsilon(1e-12));
  CHECK(1.0 + a.c_1 / a.c_mu == Approx(1.649).epsilon(1e-3));
  CHECK(a.mu_eff_minus == Approx(3.989115019106924).epsilon(1e-13));
}

TEST_CASE("cmaes: the rank-mu-only variant sets c_1 = 0 and keeps the default c_mu", "[unit]") {
  for (int n : {4, 10, 38}) {
    const CmaParameters r = CmaParameters::compute(n, default_lambda(n), Variant::RankMu);
    const CmaParameters f = CmaParameters::compute(n, default_lambda(n), Variant::Full);
    CHECK(r.c_1 == 0.0);
    CHECK(r.c_mu == f.c_mu);
    CHECK(r.weights == f.weights);
  }
}

TEST_CASE("cmaes: full CMA-ES reaches 1e-10 on the 10-D sphere within 15 % of the reference median", "[unit]") {
  // anchors.md: libcmaes default 1600 [1500-1730] over 11 seeds.
  const double m = median_evaluations("sphere", 10, Variant::Full, 11);
  CHECK(m >= 0.85 * 1600);
  CHECK(m <= 1.15 * 1600);
}

TEST_CASE("cmaes: active CMA saves evaluations on the ellipsoid", "[unit]") {
  // anchors.md: 5920 (default) vs 4550 (active) at N = 10; ask for at least 15 % fewer.
  const double full = median_evaluations("ellipsoid", 10, Variant::Full, 5);
  const double active = median_evaluations("ellipsoid", 10, Variant::Active, 5);
  CHECK(full <= 1.15 * 5920);
  CHECK(active <= 0.85 * full);
}

TEST_CASE("cmaes: results are in the user's space and consistent", "[unit]") {
  Options o;
  o.stop.target = 1e-12;
  o.seed = 3;
  const Eigen::VectorXd shift = Eigen::VectorXd::LinSpaced(6, -3.0, 2.0);
  const auto f = [&](const Eigen::VectorXd& x) { return ellipsoid(x - shift); };
  const Summary s = minimize(f, Eigen::VectorXd::Zero(6), 1.0, o);
  REQUIRE(s.termination == Termination::TargetReached);
  CHECK(f(s.best_x) == s.best_f);
  CHECK((s.best_x - shift).cwiseAbs().maxCoeff() < 1e-5);
  CHECK((s.mean - shift).cwiseAbs().maxCoeff() < 1e-4);
  CHECK(s.history.size() == static_cast<std::size_t>(s.generations));
  CHECK(s.history.back().evaluations == s.evaluations);
  CHECK(s.history.back().best_so_far == s.best_f);
  CHECK(s.runs.size() == 1);
  CHECK(s.runs[0].evaluations == s.evaluations);
}

TEST_CASE("cmaes: ask is idempotent until tell and tell refuses anything but the asked batch", "[unit]") {
  Options o;
  CmaEs es(o, Eigen::VectorXd::Ones(4));
  const auto xs = es.ask();
  REQUIRE(xs.size() == static_cast<std::size_t>(default_lambda(4)));
  CHECK(es.ask() == xs);
  std::vector<double> f(xs.size(), 1.0);
  auto moved = xs;
  moved[2][1] += 1e-12;
  CHECK_THROWS_WITH(es.tell(moved, f),
                    "tell.candidates[2]: must equal candidate 2 of the batch ask() returned (same order, same values), "
                    "got a different point");
  CHECK_THROWS_AS(es.tell(std::vector<Eigen::VectorXd>(xs.begin(), xs.end() - 1), f), granevo::InputError);
  f[3] = std::nan("");
  CHECK_THROWS_WITH(es.tell(xs, f),
                    "tell.values[3]: must be a number (tell a failed evaluation as a penalty value or +inf), got nan");
  f[3] = std::numeric_limits<double>::infinity();  // a failed evaluation ranked last is fine
  CHECK_NOTHROW(es.tell(xs, f));
  CHECK_THROWS_AS(es.tell(xs, f), granevo::InputError);  // nothing pending any more
}

TEST_CASE("cmaes: termination reasons are named", "[unit]") {
  Options o;
  o.stop.max_evaluations = 300;
  Summary s = minimize(sphere, Eigen::VectorXd::Ones(5), 0.5, o);
  CHECK(s.termination == Termination::Budget);
  CHECK(s.evaluations >= 300);
  CHECK(s.evaluations < 300 + default_lambda(5));
  CHECK(to_string(s.termination) == "budget");

  Options flat;  // a constant function: the flat-fitness rule widens sigma until tolxup
  s = minimize([](const Eigen::VectorXd&) { return 1.0; }, Eigen::VectorXd::Ones(3), 0.5, flat);
  CHECK(s.termination == Termination::TolXUp);

  Options plain;  // no target: the run converges and stops on a tolerance
  s = minimize(sphere, Eigen::VectorXd::Ones(4), 0.5, plain);
  CHECK(is_local(s.termination));
  CHECK(s.best_f < 1e-11);  // tolfun 1e-12 on a function whose minimum is 0
}

TEST_CASE("cmaes: capping the condition of C lets a run converge further across kinks", "[unit]") {
  // |x0| + |x1| + x2^2 + x3^2: the kinked coordinates need steps ~ f, the smooth ones ~ sqrt(f),
  // so cond(C) grows like 1/f. With the tutorial's termination the run stops at cond 1e14
  // (f ~ 1e-16 here); with the cap (default) it goes on until a step no longer moves the mean.
  const auto f = [](const Eigen::VectorXd& x) { return std::abs(x[0]) + std::abs(x[1]) + x[2] * x[2] + x[3] * x[3]; };
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    Options o;
    o.seed = seed;
    o.sigma0 = 0.5;
    o.stop.tolfun = 0;  // let the condition of C, not the value range or the spread, decide
    o.stop.tolx = 1e-30;
    o.stop.max_evaluations = 200000;
    o.cap_condition = false;
    const Summary stopped = minimize(f, Eigen::VectorXd::Ones(4), o.sigma0, o);
    CHECK(stopped.termination == Termination::ConditionNumber);
    o.cap_condition = true;
    CmaEs es(o, Eigen::VectorXd::Ones(4));
    double worst_condition = 0;
    while (!es.done()) {
      const auto xs = es.ask();
      std::vector<double> v;
      for (const auto& x : xs) v.push_back(f(x));
      es.tell(xs, v);
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(es.covariance());
      worst_condition = std::max(worst_condition, eig.eigenvalues().maxCoeff() / eig.eigenvalues().minCoeff());
    }
    CHECK(es.summary().termination != Termination::ConditionNumber);
    CHECK(worst_condition <= 1.05e14);  // eigenvalues near 1e-14 of the largest carry ~1 % rounding
    INFO("seed " << seed << ": capped " << es.best_f() << " vs stopped " << stopped.best_f);
    CHECK(es.best_f() < stopped.best_f);
  }
}
