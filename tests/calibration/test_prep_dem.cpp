// Sample preparation and unload-reload cycles on the real engine (CI sizes: 64 triangle
// trimers): data prepared differently (packing friction 0.25 instead of the stock 0.1) are
// recognised as a preparation difference and, once the initial packing fraction is matched,
// compare within noise; the packing fraction reached is within tolerance of the target; an
// unreachable target is refused with the reachable range; a softer tangential spring shows
// in the unload-reload modulus beyond noise, with evidence beyond the monotonic curves'. Plus
// the DEM curve -> Curve conversion with its cycle ([unit]).
#include <catch2/catch.hpp>

#include "scratch.hpp"
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "granevo/calibration/liggghts_simulator.hpp"
#include "granevo/calibration/synthetic.hpp"
#include "granevo/dem/analysis.hpp"
#include "granevo/geometry/shapes.hpp"

using namespace granevo;
using namespace granevo::calibration;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

fs::path scratch(const std::string& name) { return testing::scratch_dir("granevo_prep_dem_", name); }

SyntheticExperiment trimers(const std::string& id, double pressure, double final_strain) {
  SyntheticExperiment x;
  x.id = id;
  x.shape = geometry::build_cluster(geometry::named_shape("tri"), 0.0025);
  x.angles = geometry::named_shape("tri").angles();
  x.confining_pressure_Pa = pressure;
  x.n_particles = 64;
  x.strain_rate_per_s = 2.0;
  x.final_strain = final_strain;
  return x;
}

LiggghtsSimulatorOptions options(const fs::path& dir) {
  LiggghtsSimulatorOptions o;
  o.work_dir = dir;
  o.jobs = 2;
  return o;
}

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

}  // namespace

TEST_CASE("a DEM curve keeps its loading envelope, its unload-reload cycle and its packing fraction", "[unit][calibration]") {
  dem::StressStrainCurve c;
  auto add = [&](double e, double s, dem::LoadPhase p) {
    c.axial_strain.push_back(e);
    c.axial_stress_Pa.push_back(s);
    c.lateral_stress_Pa.push_back(85e3);
    c.volumetric_strain.push_back(0.1 * e);
    c.packing_fraction.push_back(0.53);
    c.phase.push_back(static_cast<int>(p));
  };
  using P = dem::LoadPhase;
  for (int k = 0; k <= 4; ++k) add(0.001 * k, 85e3 + 1e7 * 0.001 * k, P::Loading);       // envelope to 0.4 %
  add(0.004, 125e3, P::Loading);                                                        // repeated strain: dropped
  for (int k = 1; k <= 3; ++k) add(0.004 - 0.0001 * k, 125e3 - 1e8 * 0.0001 * k, P::Unloading);
  add(0.0037, 95e3, P::Unloading);                                                      // not decreasing: dropped
  for (int k = 1; k <= 2; ++k) add(0.0037 + 0.0001 * k, 95e3 + 1e8 * 0.0001 * k, P::Reloading);
  add(0.0040, 125e3, P::Loading);  // back at the reversal strain, on the loading phase: still reloading
  add(0.0045, 130e3, P::Loading);  // beyond: the envelope again
  const Curve curve = simulated_curve(c, 0.531);
  CHECK(curve.axial_strain == std::vector<double>{0.0, 0.001, 0.002, 0.003, 0.004, 0.0045});
  REQUIRE(curve.cycles.size() == 1);
  const auto& cy = curve.cycles[0];
  CHECK(cy.reversal_strain == 0.004);
  CHECK(cy.reversal_stress_Pa == 125e3);
  CHECK(cy.unloading.axial_strain.size() == 3);
  CHECK(cy.reloading.axial_strain.size() == 3);
  CHECK(cy.reloading.axial_strain.back() == 0.004);
  CHECK(cy.unloading.has_volumetric_strain());
  REQUIRE(curve.initial_packing_fraction);
  CHECK(*curve.initial_packing_fraction == 0.531);
  CHECK_NOTHROW(validate_curve(curve, "dem"));
  // The envelope alone is what loading_curve gave before.
  CHECK(loading_curve(c.axial_strain, c.axial_stress_Pa, c.volumetric_strain, c.phase).axial_strain.size() == 6);
}

TEST_CASE("another preparation is seen first, then matched: compare within noise, phi within tolerance", "[dem][calibration]") {
  const auto t0 = std::chrono::steady_clock::now();
  const fs::path dir = scratch("match");
  LiggghtsSimulator sim(load_effect_library(), options(dir / "runs"));
  // The "lab": the stock physics, but packed at the grains' full friction 0.25 (stock: 0.1).
  SyntheticSpec spec;
  spec.name = "packed-at-0.25";
  spec.model.protocol = {{"packing", {{"friction", 0.25}, {"growth_steps", 1500}}}};
  spec.experiments = {trimers("tri_p100k", 100e3, 0.01), trimers("tri_p200k", 200e3, 0.01)};
  spec.measurement.samples = 4;
  spec.measurement.stress_noise_Pa = 1000.0;
  spec.measurement.volumetric_noise = 2e-4;
  spec.measurement.initial_packing_fraction = true;
  spec.measurement.packing_fraction_uncertainty = 0.002;
  const Dataset data = synthesize_dataset(sim, spec);
  for (const auto& e : data.experiments) REQUIRE(e.initial_density);

  ModelSpec base;
  base.protocol = {{"packing", {{"growth_steps", 1500}}}};
  EvaluationOptions eo;
  eo.seeds = {1, 2, 3};
  eo.comparison.misfit.measured_sample_variance_factor = 0.25;
  const ModelEvaluation stock = evaluate_model(sim, data, base, eo);
  REQUIRE(stock.ok);
  const auto& sc = stock.comparison;
  INFO("stock: " << sc.preparation.statement << "; stress error " << sc.stress_rmse_rel << ", chi2 " << sc.misfit.chi2 << " / "
                 << sc.misfit.n_bins);
  CHECK(sc.preparation.differs);
  CHECK(sc.preparation.n_differ == 2);
  CHECK(sc.preparation.statement.rfind("the sample preparation differs: measured phi ", 0) == 0);
  for (const auto& e : sc.experiments) {
    CHECK(*e.packing.difference > 0.01);  // packed at 0.1, the model's samples are denser (measured: 0.018-0.019)
    std::printf("[prep] stock %s: phi sim %.4f +- %.4f vs measured %.4f (z %.1f), stress %.3f, modulus %+.3f, chi2 %.1f/%d p %.2g\n",
                e.id.c_str(), e.packing.simulated.mean, e.packing.simulated.sd, *e.packing.measured, *e.packing.z,
                e.stress_rmse_rel, e.modulus.rel_error.value_or(NAN), e.misfit.chi2, e.misfit.n_bins, e.misfit.p_value);
  }

  // Matched: the packing friction is searched per experiment (probes on seeds 1 and 2).
  // A 64-clump packing's phi scatters by ~0.005 between seeds: four probe seeds, and room
  // above the lab's 0.25 (the stock upper bound) for that scatter.
  ModelSpec matched = with_matched_preparation(base);
  matched.preparation["max_packing_friction"] = 0.35;
  matched.preparation["probe_seeds"] = {1, 2, 3, 4};
  const ModelEvaluation m = evaluate_model(sim, data, matched, eo);
  REQUIRE(m.ok);
  const auto& mc = m.comparison;
  INFO("matched: " << mc.preparation.statement << "; stress error " << mc.stress_rmse_rel << ", chi2 " << mc.misfit.chi2 << " / "
                   << mc.misfit.n_bins << ", p " << mc.misfit.p_value);
  CHECK_FALSE(mc.preparation.differs);
  REQUIRE(m.preparation.size() == 2);
  for (std::size_t i = 0; i < 2; ++i) {
    const auto& o = m.preparation[i];
    REQUIRE(o);
    CHECK(o->method == "matched");
    CHECK(o->search.usable());
    const auto& e = mc.experiments[i];
    const double target = data.experiments[i].initial_density->packing_fraction();
    // (b) the packing fraction reached by the runs (seeds 1-3, the probes' 1-4) agrees with
    // the target within its uncertainty (the measurement's, the lab sample's own scatter and
    // the seeds'); a 64-clump packing scatters by ~0.005 from seed to seed.
    CHECK(std::fabs(*e.packing.z) < 3.0);
    CHECK(std::fabs(e.packing.simulated.mean - target) < 0.01);
    CHECK(e.misfit.p_value >= 0.01);  // within noise
    std::printf("[prep] matched %s: friction %.4f (%s, %d probes), phi sim %.4f +- %.4f vs target %.4f (z %.1f), stress %.3f, "
                "modulus %+.3f, chi2 %.1f/%d p %.2g\n",
                e.id.c_str(), o->packing_friction, o->search.status.c_str(), o->search.new_probes, e.packing.simulated.mean,
                e.packing.simulated.sd, target, *e.packing.z, e.stress_rmse_rel, e.modulus.rel_error.value_or(NAN), e.misfit.chi2,
                e.misfit.n_bins, e.misfit.p_value);
  }
  // Matching phi removes much of the error, not all: near the loose end phi hardly moves with
  // the packing friction while the stiffness still does (docs/calibration.md, section 5a).
  CHECK(mc.stress_rmse_rel < 0.75 * sc.stress_rmse_rel);
  // The curve learnt is on disk: a second simulator in the same folder needs no probe.
  {
    LiggghtsSimulator again(load_effect_library(), options(dir / "runs"));
    std::vector<const Experiment*> xs;
    for (const auto& e : data.experiments) xs.push_back(&e);
    const auto outcomes = again.prepare(xs, matched);
    for (const auto& o : outcomes) {
      CHECK(o.search.usable());
      CHECK(o.reused);
    }
    CHECK(again.counters().probe_runs == 0);
  }
  // A target no packing friction reaches is refused, naming the range.
  {
    ModelSpec dense = with_matched_preparation(base, 0.70);
    const Simulation s = sim.simulate(data.experiments[0], dense, {1, 2});
    CHECK(s.replicates.empty());
    REQUIRE(s.failures.size() == 2);
    INFO(s.failures[0].message);
    CHECK(s.failures[0].message.find("cannot be reached by the packing-stage friction") != std::string::npos);
    CHECK(s.failures[0].message.find("reachable") != std::string::npos);
    REQUIRE(s.preparation);
    CHECK(s.preparation->search.status == "unreachable");
  }
  const auto c = sim.counters();
  std::printf("[prep] match test: %ld runs + %ld probe runs, %.1f core-s (probes %.1f), %.0f s wall\n", c.runs, c.probe_runs,
              c.core_seconds, c.probe_core_seconds, seconds_since(t0));
}

// Known-failing (hidden from the suite, run with its name): the engine's simulated cycles are
// wrong since its multi-cycle rewrite (see test_effects_dem.cpp and docs/triaxial.md,
// "Unload-reload cycles", known defect): with cycles the misfit came out 47-110 below the
// monotonic one instead of > 9 above it.
TEST_CASE("a softer tangential spring shows in the unload-reload modulus beyond noise", "[dem][calibration]") {
  const auto t0 = std::chrono::steady_clock::now();
  const fs::path dir = scratch("cycles");
  LiggghtsSimulator sim(load_effect_library(), options(dir / "runs"));
  SyntheticSpec spec;
  spec.name = "soft-kt-with-cycles";
  // The strain rate of the sample itself (rate_rule strain-rate, the engine's original rule):
  // the rate this test's design was measured at; the platen-speed rule would run these 64-clump
  // samples (H0 ~ 0.025 m) ~3x faster.
  const json loading = {{"rate_rule", "strain-rate"}};
  spec.model.protocol = {{"packing", {{"growth_steps", 1500}}}, {"loading", loading}};
  spec.model.effects = {{"tangential_stiffness_ratio", {{"ratio", 0.06}}}};
  // 1 /s: the rate the cycle's design (0.05 % deep at 0.3 %, 10 readings per branch) was set at.
  for (double p : {100e3, 150e3, 200e3}) {
    char id[32];
    std::snprintf(id, sizeof id, "tri_p%03dk", static_cast<int>(p / 1e3));
    SyntheticExperiment x = trimers(id, p, 0.006);
    x.strain_rate_per_s = 1.0;
    x.unload_reload = {{0.003, 0.0005}};
    spec.experiments.push_back(x);
  }
  spec.measurement.samples = 8;
  spec.measurement.stress_noise_Pa = 1000.0;
  spec.measurement.volumetric_noise = 2e-4;
  spec.measurement.cycle_strain_step = 5e-5;  // 10 readings per branch
  const Dataset data = synthesize_dataset(sim, spec);
  for (const auto& e : data.experiments) {
    REQUIRE(e.curve.cycles.size() == 1);
    CHECK(e.curve.cycles[0].unloading.size() >= 5);
    CHECK(e.curve.cycles[0].reloading.size() >= 5);
  }
  // The dataset with its cycles round-trips through the CSV format.
  write_dataset(dir / "data", data);
  const Dataset loaded = load_dataset(dir / "data");
  REQUIRE(loaded.experiments[0].curve.cycles.size() == 1);

  ModelSpec base;
  base.protocol = {{"packing", {{"growth_steps", 1500}}}, {"loading", loading}};
  EvaluationOptions eo;
  eo.seeds = {1, 2, 3, 4};
  eo.comparison.misfit.measured_sample_variance_factor = 1.0 / 8.0;
  const ModelEvaluation with = evaluate_model(sim, loaded, base, eo);
  REQUIRE(with.ok);
  Dataset monotonic = loaded;
  for (auto& e : monotonic.experiments) e.curve.cycles.clear();
  const ModelEvaluation without = evaluate_model(sim, monotonic, base, eo);
  REQUIRE(without.ok);
  int beyond = 0;
  for (std::size_t i = 0; i < with.comparison.experiments.size(); ++i) {
    const auto& e = with.comparison.experiments[i];
    const auto& w = without.comparison.experiments[i];
    REQUIRE(e.cycles.size() == 1);
    REQUIRE(e.cycles[0].compared());
    const auto& cy = e.cycles[0].modulus;
    std::printf("[prep] cycles %s: unload-reload modulus %.3g vs %.3g MPa (%+.3f, z %.1f, noise %.3f); small-strain modulus %+.3f "
                "(z %.1f); chi2 with cycle %.1f/%d (p %.2g), monotonic %.1f/%d (p %.2g)\n",
                e.id.c_str(), cy.simulated.mean / 1e6, *cy.measured / 1e6, *cy.rel_error, *cy.z, *cy.noise_sd,
                w.modulus.rel_error.value_or(NAN), w.modulus.z.value_or(NAN), e.misfit.chi2, e.misfit.n_bins, e.misfit.p_value,
                w.misfit.chi2, w.misfit.n_bins, w.misfit.p_value);
    CHECK(*cy.rel_error > 0.15);  // the stock model's contacts are stiffer than the data's
    beyond += *cy.z > 3.0;
  }
  CHECK(beyond >= 2);
  const auto& wc = with.comparison;
  const auto& mc = without.comparison;
  std::printf("[prep] cycles dataset: with cycles chi2 %.1f/%d p %.3g, unload-reload RMS error %.3f; monotonic chi2 %.1f/%d p %.3g\n",
              wc.misfit.chi2, wc.misfit.n_bins, wc.misfit.p_value, wc.unload_reload_rel_error_rms.value_or(NAN), mc.misfit.chi2,
              mc.misfit.n_bins, mc.misfit.p_value);
  CHECK(wc.misfit.p_value < 1e-3);  // with the cycles the model is beyond noise
  // The cycles add evidence of their own (three features worth > 3 sigma together). At this
  // precision (8 lab packings, 4 seeds) the monotonic curves see the softer spring too, in
  // the small-strain modulus; with 4 lab packings and 3 seeds neither is decisive at 64
  // clumps (docs/calibration.md, section 5a, "Measured").
  CHECK(wc.misfit.chi2 - mc.misfit.chi2 > 9.0);
  const auto c = sim.counters();
  std::printf("[prep] cycle test: %ld runs, %.1f core-s, %.0f s wall\n", c.runs, c.core_seconds, seconds_since(t0));
}
