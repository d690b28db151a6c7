// The comparison's sample-preparation check (measured vs simulated initial packing fraction)
// and its unload-reload cycles (the loop modulus, read at the same points on both sides, with
// its noise and its own misfit feature), on curves with known answers.
#include <catch2/catch.hpp>
#include <algorithm>
#include <cmath>

#include "granevo/calibration/comparison.hpp"
#include "granevo/geometry/shapes.hpp"

using namespace granevo;
using namespace granevo::calibration;

namespace {

constexpr double kPc = 85e3;

// A loading envelope q = 3e7 e (1 - e / 0.02) every 0.05 %, to 1 %, with (optionally) one
// cycle at `reversal`: unloading by `amplitude` in `step` steps with slope `unload`,
// reloading with slope `reload` back to the reversal strain.
Curve cycled_curve(double unload, double reload, double reversal = 0.003, double step = 1e-4, bool cycle = true,
                   double amplitude = 0.0005, double scale = 1.0) {
  Curve c;
  auto q = [scale](double e) { return scale * 3e7 * e * (1 - e / 0.02); };
  for (int k = 0; k <= 20; ++k) {
    const double e = 0.0005 * k;
    c.axial_strain.push_back(e);
    c.axial_stress_Pa.push_back(kPc + q(e));
  }
  if (cycle && std::find(c.axial_strain.begin(), c.axial_strain.end(), reversal) == c.axial_strain.end()) {
    c.axial_strain.push_back(reversal);
    c.axial_stress_Pa.push_back(kPc + q(reversal));
    std::vector<std::size_t> order(c.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::sort(order.begin(), order.end(), [&](auto a, auto b) { return c.axial_strain[a] < c.axial_strain[b]; });
    Curve s;
    for (auto i : order) s.axial_strain.push_back(c.axial_strain[i]), s.axial_stress_Pa.push_back(c.axial_stress_Pa[i]);
    c = s;
  }
  if (!cycle) return c;
  UnloadReloadCycle cy;
  cy.reversal_strain = reversal;
  cy.reversal_stress_Pa = kPc + q(reversal);
  const int n = static_cast<int>(std::lround(amplitude / step));
  for (int k = 1; k <= n; ++k) {
    const double e = reversal - k * step;
    cy.unloading.axial_strain.push_back(e);
    cy.unloading.axial_stress_Pa.push_back(cy.reversal_stress_Pa - unload * (reversal - e));
  }
  const double eb = cy.lowest_strain(), sb = cy.unloading.axial_stress_Pa.back();
  for (int k = 1; k <= n; ++k) {
    const double e = k == n ? reversal : eb + k * step;
    cy.reloading.axial_strain.push_back(e);
    cy.reloading.axial_stress_Pa.push_back(sb + reload * (e - eb));
  }
  c.cycles.push_back(cy);
  return c;
}

Experiment experiment(const std::string& id, Curve curve) {
  Experiment x;
  x.id = id;
  x.confining_pressure_Pa = kPc;
  x.shape = geometry::build_cluster(geometry::named_shape("tri"), 0.0025);
  x.n_particles = 300;
  x.strain_rate_per_s = 1.0;
  x.curve = std::move(curve);
  return x;
}

}  // namespace

TEST_CASE("a simulated cycle is read at the measured cycle's points, on the same branch", "[unit][calibration]") {
  const Curve measured = cycled_curve(1e8, 1e8);
  // The simulated cycle reverses a little later (0.31 %) and deeper (to 0.245 %), sampled finely.
  const Curve simulated = cycled_curve(0.8e8, 0.9e8, 0.0031, 2.5e-5, true, 0.00065);
  std::vector<std::size_t> kept;
  const CyclePoints p = match_cycle_points(simulated.cycles[0], measured.cycles[0], kPc, &kept);
  CHECK(kept.size() == 11);
  const auto& sc = simulated.cycles[0];
  // The reversal and the unloading points lie on the simulated unloading (slope 0.8e8 from
  // the simulated reversal), the reloading points on its reloading (slope 0.9e8 from its bottom).
  CHECK(p.deviator_Pa[0] == Approx(sc.reversal_stress_Pa - kPc - 0.8e8 * 0.0001).epsilon(1e-9));
  CHECK(p.deviator_Pa[1] == Approx(sc.reversal_stress_Pa - kPc - 0.8e8 * 0.0002).epsilon(1e-9));
  const double bottom = sc.unloading.axial_stress_Pa.back() - kPc;
  CHECK(p.deviator_Pa[6] == Approx(bottom + 0.9e8 * (0.0026 - 0.00245)).epsilon(1e-9));
  // A shallower simulated cycle (to 0.275 %) covers only the measured points above it.
  const Curve shallow = cycled_curve(0.8e8, 0.9e8, 0.0031, 2.5e-5, true, 0.00035);
  (void)match_cycle_points(shallow.cycles[0], measured.cycles[0], kPc, &kept);
  CHECK(kept == std::vector<std::size_t>{0, 1, 2, 8, 9, 10});
  // The modulus of a straight loop is its slope; of a loop with two slopes, in between.
  const CyclePoints m = cycle_points(measured.cycles[0], kPc);
  CHECK(*unload_reload_modulus(m.axial_strain, m.deviator_Pa) == Approx(1e8).epsilon(1e-9));
  const CyclePoints s = cycle_points(sc, kPc);
  const double e = *unload_reload_modulus(s.axial_strain, s.deviator_Pa);
  CHECK(e > 0.8e8);
  CHECK(e < 0.9e8);
  CHECK_FALSE(unload_reload_modulus({0.001, 0.002}, {1.0, 2.0}));
}

TEST_CASE("the unload-reload modulus error, its noise and its misfit feature", "[unit][calibration]") {
  // Monotonic branches identical; the simulated cycles 20 % softer (+-2 % between seeds).
  const Experiment x = experiment("tri_p085k", cycled_curve(1e8, 1e8));
  const SimulatedBand band =
      make_band({cycled_curve(0.78e8, 0.78e8, 0.003, 2.5e-5, true, 0.0006, 0.98), cycled_curve(0.80e8, 0.80e8, 0.003, 2.5e-5, true, 0.0006),
                 cycled_curve(0.82e8, 0.82e8, 0.003, 2.5e-5, true, 0.0006, 1.02)},
                x.curve.axial_strain);
  REQUIRE(band.replicates.front().cycles.size() == 1);
  ComparisonOptions o;
  o.noise_draws = 0;
  const ExperimentComparison c = compare_experiment(x, band, o);
  CHECK(c.stress_rmse_rel == Approx(0.0).margin(1e-9));
  REQUIRE(c.cycles.size() == 1);
  const CycleComparison& cy = c.cycles[0];
  CHECK(cy.note.empty());
  CHECK(cy.n_points_measured == 11);
  CHECK(cy.n_points_compared == 11);
  CHECK(cy.reversal_strain == 0.003);
  CHECK(cy.amplitude == Approx(0.0005));
  REQUIRE(cy.compared());
  CHECK(*cy.modulus.rel_error == Approx(-0.2).epsilon(1e-6));
  CHECK(cy.modulus.simulated.sd == Approx(0.02e8).epsilon(1e-6));
  CHECK(*cy.modulus.noise_sd == Approx(0.02 * std::sqrt(1.0 / 3.0 + 1.0)).epsilon(1e-6));
  CHECK(*cy.modulus.z < -8.0);
  // The misfit has one feature for the cycle, which carries the whole chi2.
  const auto& bins = c.misfit.bins;
  const auto it = std::find_if(bins.begin(), bins.end(), [](const MisfitBin& b) { return b.observable == "unload_reload_modulus"; });
  REQUIRE(it != bins.end());
  CHECK(it->residual == Approx(-0.2e8).epsilon(1e-6));
  CHECK(it->strain_mean == 0.003);
  CHECK(c.misfit.chi2 > 40.0);
  ComparisonOptions without = o;
  without.misfit.use_unload_reload = false;
  const ExperimentComparison w = compare_experiment(x, band, without);
  CHECK(w.misfit.n_bins == c.misfit.n_bins - 1);
  CHECK(w.misfit.chi2 < 1e-6);
  // A dataset comparison pools the cycle modulus's scatter and reports the RMS error.
  Dataset d;
  d.name = "cycles";
  d.experiments = {x, experiment("tri_p085k_b", cycled_curve(1e8, 1e8))};
  const DatasetComparison dc = compare_dataset(d, {band, band}, o);
  REQUIRE(dc.unload_reload_rel_error_rms);
  CHECK(*dc.unload_reload_rel_error_rms == Approx(0.2).epsilon(1e-6));
  REQUIRE(dc.experiments[0].cycles[0].modulus.pooled_sd);
  CHECK(*dc.experiments[0].cycles[0].modulus.pooled_sd == Approx(0.02e8).epsilon(1e-3));
  const nlohmann::json j = to_json(dc);
  CHECK(j["experiments"][0]["unload_reload"][0]["modulus_rel_error"].get<double>() == Approx(-0.2).epsilon(1e-6));
}

TEST_CASE("a cycle the simulation did not perform is reported, not compared", "[unit][calibration]") {
  const Experiment x = experiment("tri_p085k", cycled_curve(1e8, 1e8));
  const Curve flat = cycled_curve(1e8, 1e8, 0.003, 1e-4, false);
  const SimulatedBand band = make_band({flat, flat}, x.curve.axial_strain);
  ComparisonOptions o;
  o.noise_draws = 0;
  const ExperimentComparison c = compare_experiment(x, band, o);
  REQUIRE(c.cycles.size() == 1);
  CHECK_FALSE(c.cycles[0].compared());
  CHECK(c.cycles[0].note.find("did not perform cycle 1") != std::string::npos);
  for (const auto& b : c.misfit.bins) CHECK(b.observable != "unload_reload_modulus");
}

TEST_CASE("the preparation check says first when the initial packing fraction differs", "[unit][calibration]") {
  Experiment x = experiment("tri_p085k", cycled_curve(1e8, 1e8, 0.003, 1e-4, false));
  x.initial_density = InitialDensity::from_packing_fraction(0.492, 0.003);
  ComparisonOptions o;
  o.noise_draws = 0;
  Dataset d;
  d.name = "prep";
  Experiment y = x;
  y.id = "tri_p040k";
  y.confining_pressure_Pa = 40e3;
  for (auto& s : y.curve.axial_stress_Pa) s -= 45e3;
  y.initial_density = InitialDensity::from_packing_fraction(0.529, 0.003);
  d.experiments = {x, y};
  auto band_for = [&](const Experiment& e, std::vector<double> phis) {
    std::vector<Curve> reps;
    for (double phi : phis) {
      Curve c = e.curve;
      c.initial_packing_fraction = phi;
      reps.push_back(c);
    }
    return make_band(reps, e.curve.axial_strain);
  };
  const DatasetComparison c =
      compare_dataset(d, {band_for(x, {0.528, 0.530, 0.532}), band_for(y, {0.528, 0.530, 0.532})}, o);
  const PackingComparison& p = c.experiments[0].packing;
  REQUIRE(p.measured);
  CHECK(*p.measured == 0.492);
  CHECK(p.simulated.mean == Approx(0.530));
  CHECK(*p.pooled_sd == Approx(0.002));
  CHECK(*p.difference == Approx(0.038));
  CHECK(*p.noise_sd == Approx(std::sqrt(0.002 * 0.002 * (1.0 / 3.0 + 1.0) + 0.003 * 0.003)));
  CHECK(p.differs);
  CHECK_FALSE(c.experiments[1].packing.differs);
  CHECK(c.preparation.n_measured == 2);
  CHECK(c.preparation.n_differ == 1);
  CHECK(c.preparation.differs);
  INFO(c.preparation.statement);
  CHECK(c.preparation.statement.rfind("the sample preparation differs: measured phi 0.492 +- 0.003, simulated 0.530 +- 0.002 "
                                      "(triangle trimers at 85 kPa, tri_p085k",
                                      0) == 0);
  CHECK(c.preparation.statement.find("before reading the errors below") != std::string::npos);
  const nlohmann::json j = to_json(c);
  CHECK(j["preparation"]["differs"] == true);
  CHECK(j["experiments"][0]["initial_packing_fraction"]["z"].get<double>() > 9.0);

  // Matched: within noise, and the statement says so.
  const DatasetComparison m =
      compare_dataset(d, {band_for(x, {0.490, 0.492, 0.494}), band_for(y, {0.528, 0.530, 0.532})}, o);
  CHECK_FALSE(m.preparation.differs);
  CHECK(m.preparation.statement.rfind("the initial packing fraction matches the measurement in all 2 experiments", 0) == 0);
  // How far a model's packing moved against another's.
  const auto shift = packing_shift(m, c);
  REQUIRE(shift.size() == 2);
  CHECK(shift[0].shift == Approx(0.038));
  CHECK(shift[0].z > 10.0);
  CHECK(shift[1].shift == Approx(0.0).margin(1e-12));
  // Without a measured value: the simulated phi is reported, no check.
  Dataset none = d;
  for (auto& e : none.experiments) e.initial_density.reset();
  const DatasetComparison n = compare_dataset(none, {band_for(x, {0.528, 0.530}), band_for(y, {0.528, 0.530})}, o);
  CHECK(n.preparation.n_measured == 0);
  CHECK(n.preparation.statement.empty());
  CHECK(n.experiments[0].packing.simulated.mean == Approx(0.529));
}
