#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "granevo/dem/analysis.hpp"

using namespace granevo::dem;

namespace {

constexpr double kP0 = 85e3;

void push(StressStrainCurve& c, double eps, double sigma, LoadPhase phase = LoadPhase::Loading, double lateral = kP0) {
  c.axial_strain.push_back(eps);
  c.axial_stress_Pa.push_back(sigma);
  c.lateral_stress_Pa.push_back(lateral);
  c.volumetric_strain.push_back(0.3 * eps);
  c.packing_fraction.push_back(0.6);
  c.phase.push_back(static_cast<int>(phase));
}

// Duncan-Chang curve q = eps / (a + b eps): E0 = 1/a, q_ult = 1/b.
StressStrainCurve hyperbola(double e0, double q_ult, double noise_Pa = 0.0, unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  StressStrainCurve c;
  const double a = 1.0 / e0, b = 1.0 / q_ult;
  for (int i = 0; i <= 1600; ++i) {
    const double eps = 2.5e-5 * i;
    push(c, eps, kP0 + eps / (a + b * eps) + (i ? noise_Pa * n(rng) : 0.0));
  }
  return c;
}

}  // namespace

TEST_CASE("line fit is exact on a line and its error bar covers noise", "[unit]") {
  const LineFit f = fit_line({0, 1, 2, 3}, {1, 3, 5, 7});
  CHECK(f.slope == Approx(2));
  CHECK(f.intercept == Approx(1));
  CHECK(f.slope_stderr == Approx(0).margin(1e-12));
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0, 1);
  std::vector<double> x, y;
  for (int i = 0; i < 200; ++i) x.push_back(i * 0.01), y.push_back(5.0 * i * 0.01 + n(rng));
  const LineFit g = fit_line(x, y);
  CHECK(std::abs(g.slope - 5.0) < 4 * g.slope_stderr);
  CHECK(g.slope_stderr == Approx(1.0 / std::sqrt(200 * (4.0 - 0.0) / 12.0 * 1.0)).epsilon(0.2));
  CHECK(std::isnan(fit_line({1}, {2}).slope));
}

TEST_CASE("estimators on a hyperbolic stress-strain curve", "[unit]") {
  const double e0 = 30e6, q_ult = 150e3;
  const StressStrainCurve c = hyperbola(e0, q_ult);
  AnalysisSettings s;
  const Moduli m = analyse_moduli(c, s);
  CHECK(m.hyperbolic_Pa == Approx(e0).epsilon(1e-6));
  // The secant at 0.25 % is the hyperbola's chord from the origin.
  const double a = 1 / e0, b = 1 / q_ult;
  CHECK(m.secants.at(0).strain == 0.0025);
  CHECK(m.secants.at(0).modulus_Pa == Approx(1.0 / (a + b * 0.0025)).epsilon(1e-9));
  CHECK(m.secants.at(1).modulus_Pa == Approx(1.0 / (a + b * 0.005)).epsilon(1e-9));
  // The least-squares slope over 0-0.25 % lies between the tangents at the window's ends
  // and matches the slope computed here from the formula.
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int n = 0;
  for (int i = 0; i <= 100; ++i) {
    const double e = 2.5e-5 * i, q = e / (a + b * e);
    sx += e, sy += q, sxx += e * e, sxy += e * q, ++n;
  }
  const double slope = (sxy - sx * sy / n) / (sxx - sx * sx / n);
  CHECK(m.window_points == 101);
  CHECK(m.initial_slope_Pa == Approx(slope).epsilon(1e-9));
  CHECK(m.initial_slope_Pa < e0);
  CHECK(m.initial_slope_Pa > a / ((a + b * 0.0025) * (a + b * 0.0025)));  // tangent at the window's end
  CHECK(std::isnan(m.unload_reload_Pa));
  // The small-strain slope (0-0.1 %) is the same fit over the first 41 samples: steeper.
  double tx = 0, ty = 0, txx = 0, txy = 0;
  int tn = 0;
  for (int i = 0; i <= 40; ++i) {
    const double e = 2.5e-5 * i, q = e / (a + b * e);
    tx += e, ty += q, txx += e * e, txy += e * q, ++tn;
  }
  CHECK(m.small_window_points == 41);
  CHECK(m.small_strain_slope_Pa == Approx((txy - tx * ty / tn) / (txx - tx * tx / tn)).epsilon(1e-9));
  CHECK(m.small_strain_slope_Pa > m.initial_slope_Pa);
  CHECK(m.small_strain_slope_Pa < e0);
  CHECK(modulus_of(m, ModulusEstimator::SmallStrainSlope, s) == m.small_strain_slope_Pa);
  // A curve that stops short of a window cannot give that window's slope.
  AnalysisSettings wide;
  wide.window_strain = 0.05;
  CHECK(std::isnan(analyse_moduli(c, wide).initial_slope_Pa));
  CHECK(modulus_of(m, ModulusEstimator::Secant, s) == m.secants.at(0).modulus_Pa);
  CHECK(modulus_of(m, ModulusEstimator::Hyperbolic, s) == m.hyperbolic_Pa);
}

TEST_CASE("hyperbolic fit tolerates measurement noise", "[unit]") {
  const StressStrainCurve c = hyperbola(25e6, 120e3, 500.0, 7);
  const Moduli m = analyse_moduli(c, AnalysisSettings{});
  CHECK(m.hyperbolic_Pa == Approx(25e6).epsilon(0.02));
  CHECK(m.hyperbolic_rms_Pa == Approx(500).epsilon(0.1));
}

TEST_CASE("unload-reload modulus is the slope of the unloading branch", "[unit]") {
  StressStrainCurve c;
  const double e_ur = 120e6;
  double eps = 0, sigma = kP0;
  for (int i = 0; i <= 120; ++i) eps = 2.5e-5 * i, sigma = kP0 + 20e6 * eps, push(c, eps, sigma);
  const double peak = eps, top = sigma;
  for (int i = 1; i <= 20; ++i) push(c, peak - 2.5e-5 * i, top - e_ur * 2.5e-5 * i, LoadPhase::Unloading);
  const double bottom = peak - 2.5e-5 * 20, low = top - e_ur * 2.5e-5 * 20;
  for (int i = 1; i <= 20; ++i) push(c, bottom + 2.5e-5 * i, low + 0.9 * e_ur * 2.5e-5 * i, LoadPhase::Reloading);
  for (int i = 1; i <= 100; ++i) push(c, peak + 2.5e-5 * i, top + 10e6 * 2.5e-5 * i);
  AnalysisSettings s;
  s.secant_strains = {0.0025, 0.005};
  const Moduli m = analyse_moduli(c, s);
  CHECK(m.unload_reload_Pa == Approx(e_ur));
  CHECK(m.reload_Pa == Approx(0.9 * e_ur));
  CHECK(m.initial_slope_Pa == Approx(20e6));
  // The secant at 0.5 % skips the cycle and uses the loading path beyond it.
  const double sigma_05 = top + 10e6 * (0.005 - peak);
  CHECK(m.secants.at(1).modulus_Pa == Approx((sigma_05 - kP0) / 0.005));
}

TEST_CASE("several unload-reload cycles: a modulus per cycle, cycles inferred from the phases", "[unit]") {
  // Loading at 20 MPa; cycle k reverses at 0.2 % + 0.3 % k, unloads by 0.05 % at E_k and
  // reloads at 0.8 E_k back to the reversal.
  StressStrainCurve c;
  const double d = 2.5e-5;
  double eps = 0, sigma = kP0;
  push(c, eps, sigma);
  const std::vector<double> e_ur{100e6, 150e6, 200e6};
  std::vector<double> reversals;
  for (std::size_t k = 0; k < e_ur.size(); ++k) {
    for (int i = 0; i < 120 - (k ? 0 : 40); ++i) eps += d, sigma += 20e6 * d, push(c, eps, sigma);
    reversals.push_back(eps);
    const double top = sigma;
    for (int i = 1; i <= 20; ++i) push(c, eps - d * i, top - e_ur[k] * d * i, LoadPhase::Unloading);
    const double low = top - e_ur[k] * d * 20;
    for (int i = 1; i <= 20; ++i) push(c, eps - d * 20 + d * i, low + 0.8 * e_ur[k] * d * i, LoadPhase::Reloading);
    sigma = top;
  }
  for (int i = 0; i < 20; ++i) eps += d, sigma += 20e6 * d, push(c, eps, sigma);
  const Moduli m = analyse_moduli(c, AnalysisSettings{});
  REQUIRE(m.cycles.size() == 3);
  for (std::size_t k = 0; k < 3; ++k) {
    INFO("cycle " << k);
    CHECK(m.cycles[k].cycle == static_cast<int>(k));
    CHECK(m.cycles[k].unloading_Pa == Approx(e_ur[k]));
    CHECK(m.cycles[k].reloading_Pa == Approx(0.8 * e_ur[k]));
    CHECK(m.cycles[k].secant_Pa == Approx(e_ur[k]));
    CHECK(m.cycles[k].reversal_strain == Approx(reversals[k]));
    CHECK(m.cycles[k].turning_strain == Approx(reversals[k] - 20 * d));
    CHECK(m.cycles[k].unloading_points == 20);
  }
  CHECK(m.unload_reload_Pa == Approx(e_ur[0]));  // the first cycle's, as before
  CHECK(m.small_strain_slope_Pa == Approx(20e6));
  // Inferred cycle column: loading segments count the cycles before them.
  const std::vector<int> k = cycle_indices(c);
  CHECK(k.front() == 0);
  CHECK(k.back() == 3);
  for (std::size_t i = 0; i < c.size(); ++i)
    if (c.phase[i] != static_cast<int>(LoadPhase::Loading))
      CHECK((k[i] >= 0 && k[i] <= 2 && i > 0 && (k[i] == k[i - 1] || c.phase[i - 1] == 0)));
  // An explicit column is used as given; a wrong-length one is an error.
  c.cycle = k;
  CHECK(cycle_indices(c) == k);
  c.cycle.pop_back();
  CHECK_THROWS(analyse_moduli(c, AnalysisSettings{}));
}

TEST_CASE("curve figures: peak and lateral stress error", "[unit]") {
  StressStrainCurve c;
  push(c, 0, kP0, LoadPhase::Loading, kP0);
  push(c, 0.01, 2 * kP0, LoadPhase::Loading, 1.02 * kP0);
  push(c, 0.02, 1.8 * kP0, LoadPhase::Loading, 0.99 * kP0);
  const CurveFigures f = curve_figures(c, kP0);
  CHECK(f.peak_axial_stress_Pa == 2 * kP0);
  CHECK(f.strain_at_peak == 0.01);
  CHECK(f.peak_deviator_Pa == Approx(2 * kP0 - 1.02 * kP0));
  CHECK(f.lateral_stress_max_error == Approx(0.02));
  CHECK(f.lateral_stress_rms_error == Approx(std::sqrt((0.02 * 0.02 + 0.01 * 0.01) / 3)));
  CHECK(f.final_volumetric_strain == Approx(0.006));
}

TEST_CASE("replicate statistics", "[unit]") {
  const Statistics s = statistics({1, 2, 3, 4, std::nan("")});
  CHECK(s.n == 4);
  CHECK(s.mean == 2.5);
  CHECK(s.stddev == Approx(std::sqrt(5.0 / 3.0)));
  CHECK(s.stderr_mean == Approx(std::sqrt(5.0 / 3.0) / 2));
  CHECK(std::isnan(statistics({}).mean));
}
