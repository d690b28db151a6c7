// The staged diagnosis's response model on hand-made features with known answers.
#include <catch2/catch.hpp>
#include <cmath>

#include "granevo/calibration/response.hpp"

using namespace granevo;
using namespace granevo::calibration;

namespace {

// m features, base mean 100, scale 100, measured = base + scale x g_true, sigma = (sd scale)^2 I.
TargetExperiment target(const std::string& id, double pressure, const Eigen::VectorXd& g_true, double sd = 0.02) {
  TargetExperiment t;
  t.id = id;
  t.group = "tri";
  t.confining_pressure_Pa = pressure;
  t.n_particles = 300;
  const auto m = g_true.size();
  for (Eigen::Index f = 0; f < m; ++f) t.keys.push_back("stress:" + std::to_string(f));
  t.base_mean = Eigen::VectorXd::Constant(m, 100.0);
  t.scale = Eigen::VectorXd::Constant(m, 100.0);
  t.measured = t.base_mean + t.scale.cwiseProduct(g_true);
  t.sigma = Eigen::MatrixXd::Identity(m, m) * std::pow(sd * 100.0, 2);
  t.relative_variance = Eigen::VectorXd::Constant(m, 0.01);
  return t;
}

FeatureSamples samples(const std::vector<std::string>& keys, const std::vector<Eigen::VectorXd>& rows) {
  FeatureSamples f;
  f.keys = keys;
  f.samples.resize(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(keys.size()));
  for (std::size_t r = 0; r < rows.size(); ++r) f.samples.row(static_cast<Eigen::Index>(r)) = rows[r].transpose();
  f.measured = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(keys.size()));
  f.scale = Eigen::VectorXd::Constant(static_cast<Eigen::Index>(keys.size()), 50.0);
  return f;
}

// A screened experiment (base 50 per feature, scale 50) and points where the relative change
// is `slope` x x per feature (linear in x), with per-seed noise `noise` shared or not.
struct Screen {
  std::vector<ScreenedExperiment> screened;
  std::vector<ScreeningPoint> points;
};

Screen linear_screen(const std::vector<double>& pressures, const std::vector<Eigen::VectorXd>& slopes,
                     const std::vector<double>& xs, double noise, bool same_packing) {
  Screen s;
  const auto m = slopes.front().size();
  std::vector<std::string> keys;
  for (Eigen::Index f = 0; f < m; ++f) keys.push_back("stress:" + std::to_string(f));
  for (std::size_t e = 0; e < pressures.size(); ++e) {
    ScreenedExperiment x;
    x.id = "s" + std::to_string(e);
    x.group = "tri";
    x.confining_pressure_Pa = pressures[e];
    const Eigen::VectorXd b1 = Eigen::VectorXd::Constant(m, 50.0) + Eigen::VectorXd::LinSpaced(m, -noise, noise);
    const Eigen::VectorXd b2 = Eigen::VectorXd::Constant(m, 50.0) - Eigen::VectorXd::LinSpaced(m, -noise, noise);
    x.base = samples(keys, {b1, b2});
    x.seeds = {1, 2};
    x.relative_variance = Eigen::VectorXd::Constant(m, std::pow(noise / 50.0, 2) + 1e-8);
    s.screened.push_back(x);
  }
  for (double xv : xs) {
    ScreeningPoint p;
    p.x = {xv};
    p.ok = true;
    for (std::size_t e = 0; e < pressures.size(); ++e) {
      const Eigen::VectorXd shift = 50.0 * slopes[e] * xv;
      const FeatureSamples& b = s.screened[e].base;
      Eigen::VectorXd r1 = b.samples.row(0).transpose() + shift, r2 = b.samples.row(1).transpose() + shift;
      if (!same_packing) std::swap(r1, r2);  // the rows no longer pair by seed: independent packings
      p.experiments.push_back(samples(keys, {r1, r2}));
      p.seeds.push_back({1, 2});
    }
    s.points.push_back(p);
  }
  return s;
}

}  // namespace

TEST_CASE("the response model finds the parameter that explains the data", "[unit][calibration]") {
  // The measured relative change is 0.6 x the slope: the best x is 0.6.
  const Eigen::VectorXd slope = (Eigen::VectorXd(4) << 0.1, 0.2, 0.3, -0.1).finished();
  ResponseTarget t;
  t.experiments.push_back(target("s0", 85e3, 0.6 * slope));
  const Screen sc = linear_screen({85e3}, {slope}, {0.5, 1.0}, 0.0, true);
  const EffectResponse r({0.0}, sc.screened, sc.points);
  REQUIRE(r.usable());
  const EffectResponse::Change c = r.change(t.experiments[0], {0.25});
  for (Eigen::Index f = 0; f < 4; ++f) CHECK(c.g(f) == Approx(0.25 * slope(f)).margin(1e-12));
  const ResponseFit fit = best_response(t, {{&r}});
  CHECK(fit.x[0][0] == Approx(0.6).margin(0.006));
  CHECK(fit.chi2 == Approx(0.0).margin(0.5));
  CHECK(fit.gain == Approx(t.base_chi2()).epsilon(0.01));
  CHECK(fit.optimistic_gain >= fit.gain);
  // The base chi2: 0.6 x slope over sd 0.02 per feature.
  CHECK(t.base_chi2() == Approx((0.6 * slope / 0.02).squaredNorm()));
}

TEST_CASE("the response of an experiment not screened is interpolated in log pressure", "[unit][calibration]") {
  const Eigen::VectorXd lo = Eigen::VectorXd::Constant(3, 0.1), hi = Eigen::VectorXd::Constant(3, 0.3);
  const Screen sc = linear_screen({40e3, 160e3}, {lo, hi}, {1.0}, 0.0, true);
  const EffectResponse r({0.0}, sc.screened, sc.points);
  const TargetExperiment mid = target("other", 80e3, Eigen::VectorXd::Zero(3));  // halfway in log p
  const EffectResponse::Change c = r.change(mid, {1.0});
  for (Eigen::Index f = 0; f < 3; ++f) CHECK(c.g(f) == Approx(0.2));
  const TargetExperiment beyond = target("far", 400e3, Eigen::VectorXd::Zero(3));  // clamped to the nearest
  CHECK(r.change(beyond, {1.0}).g(0) == Approx(0.3));
  // A bin the screening did not see is unknown: no change, variance 1.
  TargetExperiment extra = mid;
  extra.keys[2] = "stress:99";
  const EffectResponse::Change u = r.change(extra, {1.0});
  CHECK(u.g(2) == 0.0);
  CHECK(u.var(2) == 1.0);
}

TEST_CASE("same-seed changes tell whether an effect keeps the packing", "[unit][calibration]") {
  const Eigen::VectorXd slope = Eigen::VectorXd::Constant(6, 0.2);
  const Screen same = linear_screen({85e3}, {slope}, {0.5, 1.0}, 2.0, true);
  const Screen fresh = linear_screen({85e3}, {slope}, {0.5, 1.0}, 2.0, false);
  const EffectResponse keeps({0.0}, same.screened, same.points);
  const EffectResponse repacks({0.0}, fresh.screened, fresh.points);
  CHECK(keeps.decorrelation() == Approx(0.02));   // identical per-seed changes: the floor
  CHECK(repacks.decorrelation() > 0.5);           // rows swapped: the changes scatter like two packings
  // The noisier response gives a wider bound for the same prediction.
  ResponseTarget t;
  t.experiments.push_back(target("s0", 85e3, 0.5 * slope));
  const ResponseFit a = best_response(t, {{&keeps}}), b = best_response(t, {{&repacks}});
  CHECK(a.gain == Approx(b.gain).epsilon(1e-6));
  CHECK(b.optimistic_gain > a.optimistic_gain);
}

TEST_CASE("full-design evaluations correct the screening's transfer factor", "[unit][calibration]") {
  // The screening saw half the change the full design shows.
  const Eigen::VectorXd slope = Eigen::VectorXd::Constant(5, 0.1);
  const Screen sc = linear_screen({85e3}, {slope}, {0.5, 1.0}, 0.0, true);
  EffectResponse r({0.0}, sc.screened, sc.points);
  ResponseTarget t;
  t.experiments.push_back(target("s0", 85e3, 2.0 * 0.4 * slope, 0.005));
  // Before: the best predicted x is 0.8 (twice the truth's 0.4, as the screening under-reads).
  CHECK(best_response(t, {{&r}}).x[0][0] == Approx(0.8).margin(0.01));
  FeatureSamples observed;
  observed.keys = t.experiments[0].keys;
  const Eigen::VectorXd at = t.experiments[0].base_mean + t.experiments[0].scale.cwiseProduct(2.0 * 0.8 * slope);
  observed.samples = (Eigen::MatrixXd(2, 5) << at.transpose(), at.transpose()).finished();
  observed.measured = t.experiments[0].measured;
  observed.scale = t.experiments[0].scale;
  r.calibrate_transfer(t, {{0.8}}, {{observed}});
  CHECK(r.transfer(true) == Approx(2.0).epsilon(0.01));
  CHECK(best_response(t, {{&r}}).x[0][0] == Approx(0.4).margin(0.01));
}

TEST_CASE("full-design evaluations become nodes that correct a curved response", "[unit][calibration]") {
  // The true change saturates, g(x) = sqrt(x) x slope, but the screening saw only x = 1, so
  // its interpolation is linear and puts the best fit of the truth x = 0.25 at 0.5.
  const Eigen::VectorXd slope = Eigen::VectorXd::Constant(5, 0.1);
  const Screen sc = linear_screen({85e3}, {slope}, {1.0}, 0.0, true);
  EffectResponse r({0.0}, sc.screened, sc.points);
  ResponseTarget t;
  t.experiments.push_back(target("s0", 85e3, std::sqrt(0.25) * slope, 0.002));
  double x = best_response(t, {{&r}}).x[0][0];
  CHECK(x == Approx(0.5).margin(0.01));
  auto observe = [&](double at) {
    FeatureSamples o;
    o.keys = t.experiments[0].keys;
    const Eigen::VectorXd m = t.experiments[0].base_mean + t.experiments[0].scale.cwiseProduct(std::sqrt(at) * slope);
    o.samples = (Eigen::MatrixXd(2, 5) << m.transpose(), m.transpose()).finished();
    o.measured = t.experiments[0].measured;
    o.scale = t.experiments[0].scale;
    return o;
  };
  // The refinement's order: the transfer factor from the first evaluation, then the node.
  r.calibrate_transfer(t, {{x}}, {{observe(x)}});
  REQUIRE(r.add_full_design_point(t, {x}, {observe(x)}));
  // At the node the prediction is the observation.
  CHECK(r.change(t.experiments[0], {x}).g(0) == Approx(std::sqrt(x) * slope(0)).epsilon(1e-9));
  std::vector<double> path{x};
  for (int round = 0; round < 3; ++round) {
    x = best_response(t, {{&r}}).x[0][0];
    path.push_back(x);
    REQUIRE(r.add_full_design_point(t, {x}, {observe(x)}));
  }
  // Each corrected optimum is closer to the truth than the one before, and the last within 0.03.
  for (std::size_t k = 1; k < path.size(); ++k) CHECK(std::fabs(path[k] - 0.25) < std::fabs(path[k - 1] - 0.25));
  CHECK(path.back() == Approx(0.25).margin(0.03));
  // Nothing is added for the off value, several parameters or a mismatched design.
  CHECK_FALSE(r.add_full_design_point(t, {0.0}, {observe(0.0)}));
  ResponseTarget other;
  other.experiments.push_back(target("elsewhere", 85e3, slope));
  CHECK_FALSE(r.add_full_design_point(other, {0.3}, {observe(0.3)}));
}

TEST_CASE("two effects' responses add up in a pair", "[unit][calibration]") {
  const Eigen::VectorXd a = (Eigen::VectorXd(4) << 0.2, 0.0, 0.1, 0.0).finished();
  const Eigen::VectorXd b = (Eigen::VectorXd(4) << 0.0, 0.2, 0.0, 0.1).finished();
  const Screen sa = linear_screen({85e3}, {a}, {0.5, 1.0}, 0.0, true), sb = linear_screen({85e3}, {b}, {0.5, 1.0}, 0.0, true);
  const EffectResponse ra({0.0}, sa.screened, sa.points), rb({0.0}, sb.screened, sb.points);
  ResponseTarget t;
  t.experiments.push_back(target("s0", 85e3, 0.5 * a + 0.75 * b));
  const ResponseFit alone = best_response(t, {{&ra}});
  const ResponseFit pair = best_response(t, {{&ra}, {&rb}});
  CHECK(pair.x[0][0] == Approx(0.5).margin(0.03));
  CHECK(pair.x[1][0] == Approx(0.75).margin(0.03));
  CHECK(pair.chi2 < 0.05 * alone.chi2);
}
