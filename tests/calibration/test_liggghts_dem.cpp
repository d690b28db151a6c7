// The LIGGGHTS simulator on the real engine ([dem]: small packings): deterministic per seed,
// common random numbers across models, cached, failures as statuses, physical moduli, and the
// compare / calibrate commands end to end on a synthetic dataset.
#include <catch2/catch.hpp>

#include "scratch.hpp"
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "cli.hpp"
#include "granevo/calibration/liggghts_simulator.hpp"
#include "granevo/calibration/synthetic.hpp"
#include "granevo/error.hpp"
#include "granevo/geometry/shapes.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
using namespace granevo::calibration;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

fs::path scratch(const std::string& name) { return testing::scratch_dir("granevo_cal_dem_", name); }

// A cheap experiment: 64 triangle trimers (the fewest that give the 12 lateral plates the
// 1.25 grain widths the engine requires) compressed to 0.4 % strain.
Experiment small_experiment(const std::string& id, double pressure) {
  Experiment e;
  e.id = id;
  e.shape = geometry::build_cluster(geometry::named_shape("tri"), 0.0025);
  e.confining_pressure_Pa = pressure;
  e.n_particles = 64;
  e.strain_rate_per_s = 2.0;
  e.file = id + ".csv";
  for (int k = 0; k <= 8; ++k) {
    e.curve.axial_strain.push_back(0.0005 * k);
    e.curve.axial_stress_Pa.push_back(pressure);
  }
  return e;
}

std::string pressure_id(const char* prefix, double pressure_Pa) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%sp%03dk", prefix, static_cast<int>(pressure_Pa / 1e3));
  return buf;
}

ModelSpec fast_base() {
  ModelSpec m;
  m.protocol = {{"packing", {{"growth_steps", 1500}}}};
  return m;
}

LiggghtsSimulatorOptions options(const fs::path& dir) {
  LiggghtsSimulatorOptions o;
  o.work_dir = dir;
  o.jobs = 2;
  return o;
}

}  // namespace

TEST_CASE("the LIGGGHTS simulator is deterministic per seed, shares packings across models and caches", "[dem][calibration]") {
  const fs::path dir = scratch("determinism");
  const Experiment x = small_experiment("tri_p085k", 85e3);
  LiggghtsSimulator a(load_effect_library(), options(dir / "a"));
  const Simulation s1 = a.simulate(x, fast_base(), {1, 2});
  REQUIRE(s1.failures.empty());
  REQUIRE(s1.replicates.size() == 2);
  CHECK(s1.seeds == std::vector<std::uint64_t>{1, 2});
  CHECK(s1.core_seconds > 0.0);
  // The compression reaches past the last measured strain; total stress starts at the confinement.
  for (const auto& c : s1.replicates) {
    CHECK(c.axial_strain.back() >= 0.004);
    CHECK(c.axial_stress_Pa.front() == Approx(85e3).epsilon(0.05));
    CHECK(c.has_volumetric_strain());
  }
  CHECK(s1.replicates[0].axial_stress_Pa != s1.replicates[1].axial_stress_Pa);  // seeds differ

  // A second simulator (no shared cache, fresh worker processes): the same curves bit for bit.
  LiggghtsSimulator b(load_effect_library(), options(dir / "b"));
  const Simulation s2 = b.simulate(x, fast_base(), {2});
  REQUIRE(s2.replicates.size() == 1);
  CHECK(s2.replicates[0].axial_stress_Pa == s1.replicates[1].axial_stress_Pa);
  CHECK(s2.replicates[0].volumetric_strain == s1.replicates[1].volumetric_strain);

  // Cached: no engine run the second time.
  const long runs = a.counters().runs;
  const Simulation again = a.simulate(x, fast_base(), {1});
  CHECK(a.counters().runs == runs);
  CHECK(a.counters().cache_hits >= 1);
  CHECK(again.replicates[0].axial_stress_Pa == s1.replicates[0].axial_stress_Pa);
  CHECK(again.core_seconds == 0.0);

  // Common random numbers: a friction change acts after the packing, so the two models start
  // from the same packing and differ only once the compression mobilises friction.
  const ModelSpec rough = fast_base().with({"friction", {{"coefficient", 0.6}}});
  const Simulation r = a.simulate(x, rough, {1});
  REQUIRE(r.replicates.size() == 1);
  CHECK(r.replicates[0].axial_stress_Pa.front() == s1.replicates[0].axial_stress_Pa.front());
  CHECK(r.replicates[0].axial_stress_Pa.back() > s1.replicates[0].axial_stress_Pa.back());
  // Successful run folders are removed unless kept.
  CHECK_FALSE(fs::exists(dir / "a" / "tri_p085k" / "seed_1"));
  fs::remove_all(dir);
}

TEST_CASE("an engine error in an effect's deck text is a failed replicate, never a crash", "[dem][calibration]") {
  const fs::path dir = scratch("failure");
  LiggghtsSimulator sim(load_effect_library({fs::path(GRANEVO_SOURCE_DIR) / "tests/data/effects_failing"}), options(dir));
  const Experiment x = small_experiment("tri_p085k", 85e3);
  const Simulation s = sim.simulate(x, fast_base().with({"broken_engine", {{"amount", 0.5}}}), {1, 2});
  CHECK(s.replicates.empty());
  REQUIRE(s.failures.size() == 2);
  CHECK_THAT(s.failures[0].message, Catch::Contains("LIGGGHTS") && Catch::Contains("no_such_fix_style"));
  CHECK_THAT(s.failures[0].message, Catch::Contains("run folder"));
  CHECK(sim.counters().failures == 2);
  // evaluate_model turns it into ok = false with the engine's message.
  Dataset d;
  d.name = "one";
  d.experiments = {x};
  EvaluationOptions eo;
  eo.seeds = {1, 2};
  const ModelEvaluation ev = evaluate_model(sim, d, fast_base().with({"broken_engine", {{"amount", 0.5}}}), eo);
  CHECK_FALSE(ev.ok);
  CHECK_THAT(ev.message, Catch::Contains("0 of 2 replicates succeeded") && Catch::Contains("no_such_fix_style"));
  fs::remove_all(dir);
}

TEST_CASE("simulated moduli and strengths of the stock model are in a physical band", "[dem][calibration]") {
  // 64 triangle trimers at 40 and 170 kPa, 3 seeds: the initial modulus (0-0.25 %) of these
  // polymer-bead packings is tens of MPa (the notes: 20-40 MPa at 85 kPa) and rises with
  // pressure; the peak friction angle of a frictional trimer packing is 20-45 degrees.
  const fs::path dir = scratch("physical");
  LiggghtsSimulator sim(load_effect_library(), options(dir));
  SyntheticSpec spec;
  spec.model = fast_base();
  for (double p : {40e3, 170e3}) {
    SyntheticExperiment e;
    e.id = pressure_id("", p);
    e.shape = geometry::build_cluster(geometry::named_shape("tri"), 0.0025);
    e.angles = geometry::named_shape("tri").angles();
    e.confining_pressure_Pa = p;
    e.n_particles = 64;
    e.strain_rate_per_s = 2.0;
    e.final_strain = 0.02;
    spec.experiments.push_back(e);
  }
  spec.measurement.samples = 3;
  const Dataset d = synthesize_dataset(sim, spec);
  std::vector<double> moduli;
  for (const auto& e : d.experiments) {
    const auto q = deviator_stress(e.curve, e.confining_pressure_Pa);
    const auto E = least_squares_modulus()(e.curve.axial_strain, q);
    REQUIRE(E);
    moduli.push_back(*E);
    const double peak = *std::max_element(q.begin(), q.end());
    const double s1 = peak + e.confining_pressure_Pa, s3 = e.confining_pressure_Pa;
    const double phi_deg = std::asin((s1 - s3) / (s1 + s3)) * 180.0 / M_PI;
    INFO(e.id << ": modulus " << *E / 1e6 << " MPa, peak deviator " << peak / 1e3 << " kPa, friction angle " << phi_deg);
    CHECK(*E > 5e6);
    CHECK(*E < 200e6);
    CHECK(phi_deg > 15.0);
    CHECK(phi_deg < 50.0);
  }
  CHECK(moduli[1] > moduli[0]);
  fs::remove_all(dir);
}

TEST_CASE("compare and calibrate end to end: the error falls and the updated model compares better", "[dem][calibration]") {
  // A synthetic dataset from the stock model with grain friction 0.45 (3 pressures, 64
  // trimers, 1 % strain, each "lab" curve the mean of 4 packings); calibrate adds friction.
  const fs::path dir = scratch("cli");
  const fs::path data = dir / "data";
  {
    LiggghtsSimulator sim(load_effect_library(), options(dir / "gen"));
    SyntheticSpec spec;
    spec.name = "friction-045";
    spec.model = fast_base().with({"friction", {{"coefficient", 0.45}}});
    for (double p : {40e3, 90e3, 160e3}) {
      SyntheticExperiment e;
      e.id = pressure_id("tri_", p);
      e.shape = geometry::build_cluster(geometry::named_shape("tri"), 0.0025);
      e.angles = geometry::named_shape("tri").angles();
      e.confining_pressure_Pa = p;
      e.n_particles = 64;
      e.strain_rate_per_s = 2.0;
      e.final_strain = 0.0095;
      spec.experiments.push_back(e);
    }
    spec.measurement.samples = 4;
    spec.measurement.stress_noise_Pa = 1000;
    spec.measurement.volumetric_noise = 2e-4;
    write_dataset(data, synthesize_dataset(sim, spec));
  }
  io::write_json(dir / "base.json", to_json(fast_base()));
  const std::vector<std::string> common = {"--seeds", "3", "--measured-sample-factor", "0.25", "--quiet"};
  auto args = [&](std::vector<std::string> a) {
    a.insert(a.end(), common.begin(), common.end());
    return a;
  };
  const auto c1 = testing::run_cli(args({"compare", data.string(), "--model", (dir / "base.json").string(), "--out", (dir / "c1").string()}));
  INFO(c1.out << c1.err);
  REQUIRE(c1.exit_code == 0);
  const json before = io::read_json(dir / "c1" / "comparison.json");
  REQUIRE(before["experiments"].size() == 3);
  for (const auto& e : before["experiments"]) {
    CHECK(e.contains("id"));
    CHECK(e["stress_rmse_rel"].is_number());
    CHECK(e["modulus_rel_error"].is_number());
    CHECK(e["peak_rel_error"].get<double>() < 0.0);  // the stock friction is too low: under-predicted
  }
  CHECK(fs::exists(dir / "c1" / "overlay.png"));
  CHECK(fs::exists(dir / "c1" / "residuals.png"));
  CHECK(fs::exists(dir / "c1" / "report.md"));

  const auto k = testing::run_cli(args({"calibrate", data.string(), "--model", (dir / "base.json").string(), "--add", "friction",
                                        "--budget", "7", "--out", (dir / "cal").string()}));
  INFO(k.out << k.err);
  REQUIRE(k.exit_code == 0);
  const json cal = io::read_json(dir / "cal" / "calibration.json");
  REQUIRE(cal["status"] == "ok");
  CHECK(cal["history"].size() == 7);
  const double fitted = cal["best_values"][0].get<double>();
  CHECK(fitted > 0.3);
  CHECK(fitted < 0.7);
  // Best so far never rises; the error after is below the error before.
  double best = 1e300;
  for (const auto& s : cal["history"]) {
    if (s["best_misfit"].is_number()) {
      CHECK(s["best_misfit"].get<double>() <= best);
      best = s["best_misfit"].get<double>();
    }
  }
  // The error falls most of the way to what the true model itself scores on these seeds (the
  // seed noise of 64-grain packings is the floor, so a fixed fraction of the error before
  // would be a statement about the noise, not the fit); the truth is clearly better than the
  // base. (With 5 evaluations the search stopped on its grid point 0.525: 40.5 % -> 16.6 %
  // against the truth's 7.2 %; hence 7.)
  io::write_json(dir / "truth.json", to_json(fast_base().with({"friction", {{"coefficient", 0.45}}})));
  const auto ct = testing::run_cli(args({"compare", data.string(), "--model", (dir / "truth.json").string(), "--out",
                                         (dir / "ct").string(), "--no-plot"}));
  REQUIRE(ct.exit_code == 0);
  const double truth_error = io::read_json(dir / "ct" / "comparison.json")["stress_rmse_rel"].get<double>();
  INFO("error before " << cal["error_before"] << ", after " << cal["error_after"] << ", true model " << truth_error);
  CHECK(truth_error < 0.9 * cal["error_before"].get<double>());
  CHECK(cal["error_after"].get<double>() < cal["error_before"].get<double>());
  const double before_error = cal["error_before"].get<double>();
  CHECK(cal["error_after"].get<double>() <= truth_error + 0.25 * (before_error - truth_error));
  CHECK(fs::exists(dir / "cal" / "calibration.png"));
  CHECK(fs::exists(dir / "cal" / "history.csv"));
  const json model = io::read_json(dir / "cal" / "model.json");
  CHECK(model["effects"][0]["name"] == "friction");

  // The next compare uses the updated model: same seeds, lower error.
  const auto c2 = testing::run_cli(args({"compare", data.string(), "--model", (dir / "cal" / "model.json").string(), "--out",
                                         (dir / "c2").string()}));
  REQUIRE(c2.exit_code == 0);
  const json after = io::read_json(dir / "c2" / "comparison.json");
  CHECK(after["stress_rmse_rel"].get<double>() == Approx(cal["error_after"].get<double>()).epsilon(1e-9));
  CHECK(after["stress_rmse_rel"].get<double>() < before["stress_rmse_rel"].get<double>());
  fs::remove_all(dir);
}
