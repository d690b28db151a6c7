// [dem] tests: real LIGGGHTS runs on small packings (seconds each).
#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>

#include "cli.hpp"
#include "dem_test_support.hpp"
#include "granevo/dem/deck.hpp"
#include "granevo/dem/triaxial.hpp"
#include "granevo/error.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
using namespace granevo::dem;
using granevo::testing::dem_run_dir;
using granevo::testing::quick_protocol;

TEST_CASE("consolidation reaches the confining stress within 2 % at 40, 85 and 170 kPa", "[dem]") {
  for (double p0 : {40e3, 85e3, 170e3}) {
    TriaxialProtocol p = quick_protocol(150, 0.001);
    p.loading.confining_pressure_Pa = p0;
    RunOptions o;
    o.run_dir = dem_run_dir("confining_" + std::to_string(static_cast<int>(p0)));
    const TriaxialResult r = run_triaxial(Particle::from_shape("trimer:120"), p, 11, o);
    INFO("p0 = " << p0 << ": " << r.message);
    REQUIRE(r.ok());
    CHECK(std::abs(r.confining_pressure_measured_Pa / p0 - 1) < 0.02);
    CHECK(std::abs(r.axial_stress_consolidated_Pa / p0 - 1) < 0.02);
    CHECK(r.consolidation_stress_error < 0.02);
    // The lateral servo holds the confinement during the (short) compression too.
    CHECK(r.figures.lateral_stress_max_error < 0.05);
  }
}

TEST_CASE("consolidation copes with contacts stiffer than the servo gain assumes", "[dem]") {
  // Hertzian contacts matched to the linear stiffness at 30 kPa, confined at 200 kPa: the
  // contacts are ~2.4x stiffer (and more damped) than the servo admittance assumes. Before
  // the gain adapted, this packing stalled static 6-27 % below the lateral target in every
  // attempt; now consolidation halves the gain and reaches the target.
  TriaxialProtocol p = quick_protocol(64, 0.001);
  nlohmann::json j = p.to_json();
  j["contact"]["normal_model"] = "hertz/stiffness";
  j["contact"]["model_keywords"] = "tangential_damping on";
  const auto per_class = [](double grain, double wall) {
    return nlohmann::json{{"grain", grain}, {"lateral_wall", wall}, {"platen", wall}};
  };
  j["contact"]["properties"] = {{"kn", per_class(37656611462.60656, 26627245321.716175)},
                                {"kt", per_class(7531322292.521313, 5325449064.343236)},
                                {"gamman", per_class(393121188.1247229, 69494664.48777601)},
                                {"gammat", per_class(393121188.1247229, 69494664.48777601)}};
  j["numerics"]["timestep_fraction"] = 0.06502351153592346;
  j["loading"]["confining_pressure_Pa"] = 200e3;
  j["loading"]["strain_rate_per_s"] = 2.0;
  p = TriaxialProtocol::from_json(j);
  RunOptions o;
  o.run_dir = dem_run_dir("stiff_hertz");
  const TriaxialResult r = run_triaxial(Particle::from_shape("tri"), p, 2533427548ULL, o);
  INFO(r.message);
  REQUIRE(r.ok());
  CHECK(r.servo_gain_scale < 1.0);  // the adaptation was needed, and it is reported
  CHECK(std::abs(r.confining_pressure_measured_Pa / 200e3 - 1) < 0.02);
  CHECK(r.consolidation_stress_error < 0.02);
  CHECK(r.youngs_modulus_Pa > 1e6);
  CHECK(r.youngs_modulus_Pa < 1e9);
}

TEST_CASE("a triangle-trimer packing is free of interlocked clumps", "[dem]") {
  TriaxialProtocol p = quick_protocol(200, 0.001);
  RunOptions o;
  o.run_dir = dem_run_dir("triangle_overlap");
  const TriaxialResult r = run_triaxial(Particle::from_shape("tri"), p, 3, o);
  INFO(r.message);
  REQUIRE(r.ok());
  // A clean packing stays far below the interlocking overlaps (up to 0.9 R) seen when
  // clumps are grown from too small a radius.
  CHECK(r.max_overlap_ratio < 0.03);
  CHECK(r.max_overlap_ratio > 0.0);
}

TEST_CASE("polydisperse clumps: three size classes of a trimer pack and compress", "[dem]") {
  // LIGGGHTS wants one multisphere body type per template; with one shared type every
  // polydisperse clump run failed ("multisphere template types have to be unique").
  TriaxialProtocol p = quick_protocol(100, 0.002);
  p.particles.size_distribution = {{0.8, 1.0 / 3}, {1.0, 1.0 / 3}, {1.2, 1.0 / 3}};
  RunOptions o;
  o.run_dir = dem_run_dir("polydisperse");
  const TriaxialResult r = run_triaxial(Particle::from_shape("tri"), p, 7, o);
  INFO(r.message);
  REQUIRE(r.ok());  // the run also checks every grown radius is R x one of the scales
  CHECK(r.consolidation_stress_error < 0.02);
  CHECK(r.youngs_modulus_Pa > 1e6);
  const std::string deck = io::read_text(o.run_dir / "deck");
  for (const char* t : {"pts1 all particletemplate/multisphere", "pts3 all particletemplate/multisphere", " type 3 mass "})
    CHECK(deck.find(t) != std::string::npos);
}

TEST_CASE("interlocked packings are rejected, not measured", "[dem]") {
  // Grown from 0.35 R a sphere fits through a triangle's central hole (possible below
  // 0.577 R): a tight overlap limit must catch what that does.
  TriaxialProtocol p = quick_protocol(200, 0.001);
  p.packing.initial_radius_fraction = 0.35;
  p.packing.insertion_packing_fraction = 0.45;
  p.packing.max_overlap_ratio = 0.02;
  p.packing.max_attempts = 2;
  RunOptions o;
  o.run_dir = dem_run_dir("triangle_interlocked");
  const TriaxialResult r = run_triaxial(Particle::from_shape("tri"), p, 3, o);
  INFO(r.status << ": " << r.message << " overlap " << r.max_overlap_ratio);
  REQUIRE(!r.rejected_packings.empty());
  CHECK(r.rejected_packings.front().find("interlocked") != std::string::npos);
  if (r.ok()) CHECK(r.max_overlap_ratio <= 0.02);
  else CHECK(r.message.find("no clean packing") != std::string::npos);
}

TEST_CASE("the modulus is finite, positive and in a physical band", "[dem]") {
  TriaxialProtocol p;  // the full default protocol, smaller packing
  p.particles.count = 250;
  RunOptions o;
  o.run_dir = dem_run_dir("modulus_band");
  const TriaxialResult r = run_triaxial(Particle::from_shape("trimer:120"), p, 5, o);
  INFO(r.message);
  REQUIRE(r.ok());
  // 3-D printed trimers at 85 kPa measured 20-80 MPa (Miskin & Jaeger 2013).
  CHECK(r.youngs_modulus_Pa > 10e6);
  CHECK(r.youngs_modulus_Pa < 150e6);
  CHECK(r.curve.axial_strain.back() >= 0.04);
  CHECK(r.figures.peak_axial_stress_Pa > 1.5 * p.loading.confining_pressure_Pa);
  CHECK(r.inertial_number < 1e-3);
  CHECK(r.packing_fraction > 0.4);
  CHECK(r.packing_fraction < 0.7);
  for (const char* f : {"deck", "log", "stress_strain.csv", "result.json", "packing.vtk"})
    CHECK(std::filesystem::exists(o.run_dir / f));
}

TEST_CASE("the same seed gives the same curve, another seed another", "[dem]") {
  const TriaxialProtocol p = quick_protocol(120);
  const Particle dimer = Particle::from_shape("dimer");
  RunOptions o;
  o.run_dir = dem_run_dir("same_seed_a");
  const TriaxialResult a = run_triaxial(dimer, p, 21, o);
  o.run_dir = dem_run_dir("same_seed_b");
  const TriaxialResult b = run_triaxial(dimer, p, 21, o);
  o.run_dir = dem_run_dir("same_seed_c");
  const TriaxialResult c = run_triaxial(dimer, p, 22, o);
  REQUIRE(a.ok());
  REQUIRE(b.ok());
  REQUIRE(c.ok());
  CHECK(a.curve.axial_strain == b.curve.axial_strain);
  CHECK(a.curve.axial_stress_Pa == b.curve.axial_stress_Pa);
  CHECK(a.curve.lateral_stress_Pa == b.curve.lateral_stress_Pa);
  CHECK(a.youngs_modulus_Pa == b.youngs_modulus_Pa);
  CHECK(a.curve.axial_stress_Pa != c.curve.axial_stress_Pa);
}

TEST_CASE("a broken deck gives a failed status with LIGGGHTS' message and the caller survives", "[dem]") {
  const std::string good = default_triaxial_template();
  const auto write_template = [](const std::string& name, const std::string& text) {
    const auto path = dem_run_dir(name) / "broken.template";
    io::write_text(path, text);
    return path.string();
  };
  TriaxialProtocol p = quick_protocol(100);
  RunOptions o;

  SECTION("an unknown command at set-up") {
    std::string text = good;
    text.replace(text.find("neigh_modify    delay 0"), 0, "bogus_command 1 2 3\n");
    p.deck.template_path = write_template("broken_setup", text);
    o.run_dir = dem_run_dir("broken_setup_run");
    const TriaxialResult r = run_triaxial(Particle::from_shape("tri"), p, 1, o);
    CHECK(r.status == "failed");
    CHECK(r.message.find("ERROR: Unknown command: bogus_command 1 2 3") != std::string::npos);
    CHECK(r.log_path == (std::filesystem::absolute(o.run_dir) / "log").lexically_normal().string());
  }
  SECTION("a bad command just before the compression (after packing)") {
    p.deck.fragments.push_back({"before_shear", "fix oops all nonexistent_style 3"});
    o.run_dir = dem_run_dir("broken_shear_run");
    const TriaxialResult r = run_triaxial(Particle::from_shape("tri"), p, 1, o);
    CHECK(r.status == "failed");
    CHECK(r.message.find("ERROR") != std::string::npos);
    CHECK(r.message.find("nonexistent_style") != std::string::npos);
  }
  SECTION("a timeout kills the worker") {
    o.run_dir = dem_run_dir("timeout_run");
    o.timeout_s = 0.5;
    const TriaxialResult r = run_triaxial(Particle::from_shape("tri"), p, 1, o);
    CHECK(r.status == "failed");
    CHECK(r.message.find("timed out") != std::string::npos);
  }
  SECTION("unknown placeholders are an input error before LIGGGHTS starts") {
    p.deck.template_path = write_template("broken_placeholder", good + "\n{{no_such_value}}\n");
    o.run_dir = dem_run_dir("broken_placeholder_run");
    CHECK_THROWS_AS(run_triaxial(Particle::from_shape("tri"), p, 1, o), InputError);
  }
  // Still here: the test process survived every broken deck.
  SUCCEED();
}

TEST_CASE("invalid input is refused before LIGGGHTS runs", "[dem]") {
  RunOptions o;
  o.run_dir = dem_run_dir("invalid_input");
  TriaxialProtocol p = quick_protocol(100);
  geometry::Cluster overlapping{0.5, {{0, 0, 0}, {0.5, 0, 0}}};
  CHECK_THROWS_WITH(run_triaxial(Particle(overlapping), p, 1, o), Catch::Contains("overlap"));
  geometry::Cluster apart{0.5, {{0, 0, 0}, {3, 0, 0}}};
  CHECK_THROWS_WITH(run_triaxial(Particle(apart), p, 1, o), Catch::Contains("connected"));
  p.loading.confining_pressure_Pa = 5e7;
  CHECK_THROWS_WITH(run_triaxial(Particle::from_shape("tri"), p, 1, o), Catch::Contains("unreachable"));
  TriaxialProtocol few = quick_protocol(4);
  CHECK_THROWS_WITH(run_triaxial(Particle::from_shape("rod3"), few, 1, o), Catch::Contains("particles.count"));
  TriaxialProtocol narrow = quick_protocol(60);
  CHECK_THROWS_WITH(run_triaxial(Particle(), narrow, 1, o), Catch::Contains("sphere diameters wide"));
  TriaxialProtocol fast = quick_protocol(100);
  fast.numerics.timestep_s = 5e-6;
  CHECK_THROWS_WITH(run_triaxial(Particle::from_shape("tri"), fast, 1, o), Catch::Contains("timestep"));
}

TEST_CASE("ten evaluations in one process do not grow memory without bound", "[dem]") {
  const TriaxialProtocol p = quick_protocol(100, 0.0005);
  const Particle dimer = Particle::from_shape("dimer");
  for (bool isolated : {false, true}) {
    std::vector<long> rss;
    for (int i = 0; i < 10; ++i) {
      RunOptions o;
      o.run_dir = dem_run_dir("memory_" + std::to_string(i));
      o.isolated = isolated;
      const TriaxialResult r = run_triaxial(dimer, p, 100 + i, o);
      INFO(r.message);
      REQUIRE(r.ok());
      rss.push_back(granevo::testing::resident_bytes());
    }
    // In-process, LIGGGHTS keeps ~50 kB per instance once the allocator has been trimmed;
    // isolated, the caller holds nothing of the engine.
    const double per_eval = static_cast<double>(rss.back() - rss[1]) / 8.0;
    INFO((isolated ? "isolated" : "in-process") << ": RSS " << rss[1] / 1e6 << " MB -> " << rss.back() / 1e6 << " MB");
    CHECK(per_eval < (isolated ? 0.2e6 : 1e6));
  }
}

TEST_CASE("replicates: mean, standard error, common random numbers", "[dem]") {
  const TriaxialProtocol p = quick_protocol(120);
  ReplicateOptions o;
  o.run.run_dir = dem_run_dir("replicates");
  const auto seeds = replicate_seeds(40, 3);
  const ModulusEstimate e = evaluate_modulus(Particle::from_shape("dimer"), p, seeds, o);
  REQUIRE(e.ok());
  CHECK(e.seeds == seeds);
  REQUIRE(e.values_Pa.size() == 3);
  const Statistics s = statistics(e.values_Pa);
  CHECK(e.mean_Pa == Approx(s.mean));
  CHECK(e.stderr_Pa == Approx(s.stddev / std::sqrt(3.0)));
  CHECK(e.stderr_Pa > 0);
  CHECK(e.runs.front().run_dir.find("seed_40") != std::string::npos);
  // Without common random numbers the seeds depend on the shape.
  o.common_random_numbers = false;
  o.run.run_dir = dem_run_dir("replicates_independent");
  TriaxialProtocol one = p;
  const ModulusEstimate f = evaluate_modulus(Particle::from_shape("dimer"), one, {40}, o);
  CHECK(f.seeds.front() != 40);
}

TEST_CASE("granevo triaxial writes its outputs and exits non-zero for a broken template", "[dem]") {
  const auto out = dem_run_dir("cli_ok");
  const auto r = granevo::testing::run_cli({"triaxial", "--shape", "dimer", "--particles", "100", "--seeds", "2",
                                            "--set", "loading.final_strain=0.003", "--out", out.string()});
  INFO(r.out << r.err);
  CHECK(r.exit_code == 0);
  for (const char* f : {"deck", "log", "stress_strain.csv", "result.json", "packing.vtk", "stress_strain.png"})
    CHECK(std::filesystem::exists(out / f));
  const auto j = io::read_json(out / "result.json");
  CHECK(j.at("status") == "ok");
  CHECK(j.at("youngs_modulus_Pa").get<double>() > 0);
  CHECK(j.at("youngs_modulus_stderr_Pa").get<double>() > 0);
  CHECK(std::abs(j.at("confining_pressure_measured_Pa").get<double>() / 85e3 - 1) < 0.02);
  CHECK(j.at("core_seconds").get<double>() > 0);

  const auto bad_dir = dem_run_dir("cli_bad");
  std::string text = default_triaxial_template();
  text.replace(text.find("neigh_modify    delay 0"), 0, "bogus_command 1 2 3\n");
  io::write_text(bad_dir / "bad.template", text);
  const auto b = granevo::testing::run_cli({"triaxial", "--shape", "tri", "--particles", "100", "--template",
                                            (bad_dir / "bad.template").string(), "--out", (bad_dir / "out").string()});
  CHECK(b.exit_code != 0);
  const auto bj = io::read_json(bad_dir / "out" / "result.json");
  CHECK(bj.at("status") == "failed");
  CHECK(bj.at("message").get<std::string>().find("Unknown command: bogus_command") != std::string::npos);
}

TEST_CASE("a packing-only run returns the consolidated state of the full test, and costs only the packing", "[dem]") {
  // loading.stop_after = "packing": the same packing as the full test with the same seed (the
  // trajectories are identical up to the compression), no curve, no shear stage.
  TriaxialProtocol full = quick_protocol(100, 0.001);
  TriaxialProtocol packing = full;
  packing.loading.stop_after = "packing";
  RunOptions o;
  o.run_dir = dem_run_dir("packing_only");
  const TriaxialResult r = run_triaxial(Particle::from_shape("rod2"), packing, 4, o);
  o.run_dir = dem_run_dir("packing_only_full");
  const TriaxialResult f = run_triaxial(Particle::from_shape("rod2"), full, 4, o);
  INFO(r.message << " / " << f.message);
  REQUIRE(r.ok());
  REQUIRE(f.ok());
  CHECK(r.curve.size() == 0);
  CHECK(std::isnan(r.youngs_modulus_Pa));
  CHECK(r.packing_fraction == f.packing_fraction);
  CHECK(r.confining_pressure_measured_Pa == f.confining_pressure_measured_Pa);
  CHECK(r.packing_fraction > 0.4);
  CHECK(r.packing_fraction < 0.75);
  CHECK(std::abs(r.confining_pressure_measured_Pa / 85e3 - 1) < 0.02);
  long long shear_steps = 0;
  for (const auto& s : f.stages)
    if (s.name == "shear") shear_steps = s.steps;
  CHECK(shear_steps > 0);
  for (const auto& s : r.stages) CHECK(s.name != "shear");
  CHECK(r.steps == f.steps - shear_steps);
  CHECK(std::filesystem::exists(o.run_dir / "packing.vtk"));
}

TEST_CASE("several unload-reload cycles in one test: every sample tagged, a modulus per cycle", "[dem]") {
  TriaxialProtocol p = quick_protocol(100, 0.005);
  p.loading.unload_reload.cycles = {{0.002, 0.0003}, {0.004, 0.0004}};
  p.loading.unload_reload.enabled = true;
  RunOptions o;
  o.run_dir = dem_run_dir("cycles");
  const TriaxialResult r = run_triaxial(Particle::from_shape("tri"), p, 6, o);
  INFO(r.message);
  REQUIRE(r.ok());
  // The branches come in order: loading 0, unloading 0, reloading 0, loading 1, ..., loading 2.
  std::vector<std::pair<int, int>> branches;
  for (std::size_t i = 0; i < r.curve.size(); ++i)
    if (branches.empty() || branches.back() != std::make_pair(r.curve.phase[i], r.curve.cycle[i]))
      branches.emplace_back(r.curve.phase[i], r.curve.cycle[i]);
  const std::vector<std::pair<int, int>> expected{{0, 0}, {1, 0}, {2, 0}, {0, 1}, {1, 1}, {2, 1}, {0, 2}};
  CHECK(branches == expected);
  REQUIRE(r.moduli.cycles.size() == 2);
  for (std::size_t k = 0; k < 2; ++k) {
    const CycleModulus& c = r.moduli.cycles[k];
    const UnloadReloadCycle& want = p.loading.unload_reload.cycles[k];
    INFO("cycle " << k << ": reversal " << c.reversal_strain << ", turning " << c.turning_strain << ", unloading "
                  << c.unloading_Pa << " Pa, secant " << c.secant_Pa << " Pa, loading " << r.moduli.small_strain_slope_Pa);
    // The platen reverses at the requested strain (the last sample before the reversal is up
    // to one sample interval earlier) and turns back after the amplitude.
    CHECK(c.reversal_strain == Approx(want.at_strain).margin(1.5 * p.loading.sample_strain));
    CHECK(c.reversal_strain - c.turning_strain == Approx(want.amplitude).margin(2 * p.loading.sample_strain));
    // Unloading probes the contacts: stiffer than the loading path, which has softened by
    // friction up to the reversal (its secant there).
    const double loading_secant = (c.reversal_stress_Pa - r.curve.axial_stress_Pa.front()) / c.reversal_strain;
    CHECK(c.unloading_Pa > 1.2 * loading_secant);
    CHECK(c.secant_Pa > loading_secant);
    CHECK(c.unloading_points >= 5);
  }
  CHECK(r.moduli.unload_reload_Pa == r.moduli.cycles[0].unloading_Pa);
  // The CSV carries the cycle column.
  const std::string csv = io::read_text(o.run_dir / "stress_strain.csv");
  CHECK(csv.rfind("axial_strain,axial_stress_Pa,lateral_stress_Pa,volumetric_strain,packing_fraction,phase,cycle\n", 0) == 0);
}

TEST_CASE("runs in one long-lived worker give the same curves bit for bit as one fresh worker per run", "[dem]") {
  // Different shapes, pressures and seeds, a run that fails inside LIGGGHTS without ending the
  // worker (unreachable consolidation), one whose deck error ends it, and a timeout.
  struct Job {
    std::string name, shape;
    int clumps;
    double pressure_Pa;
    std::uint64_t seed;
    std::string breaks;  // "", "consolidation", "deck", "timeout"
  };
  const std::vector<Job> jobs{{"tri85", "tri", 100, 85e3, 1, ""},
                              {"rod2_40", "rod2", 100, 40e3, 2, ""},
                              {"unconsolidated", "tri", 100, 85e3, 3, "consolidation"},
                              {"rod3_170", "rod3", 130, 170e3, 4, ""},
                              {"deck_error", "tri", 100, 85e3, 5, "deck"},
                              {"sphere", "sphere", 150, 85e3, 6, ""},
                              {"timeout", "tri", 100, 85e3, 7, "timeout"},
                              {"tri85_again", "tri", 100, 85e3, 1, ""}};
  const auto run = [&](const Job& j, bool reuse) {
    TriaxialProtocol p = quick_protocol(j.clumps, 0.0008);
    p.loading.confining_pressure_Pa = j.pressure_Pa;
    if (j.shape == "sphere") p.walls.lateral_plates = 8;
    if (j.breaks == "consolidation") p.consolidation.max_time_s = 0.003;
    if (j.breaks == "deck") p.deck.fragments.push_back({"before_shear", "fix oops all nonexistent_style 3"});
    RunOptions o;
    o.run_dir = dem_run_dir("reuse_" + std::string(reuse ? "one_" : "fresh_") + j.name);
    o.reuse_worker = reuse;
    if (j.breaks == "timeout") o.timeout_s = 0.3;
    return run_triaxial(Particle::from_shape(j.shape), p, j.seed, o);
  };
  std::vector<TriaxialResult> reused, fresh;
  for (const auto& j : jobs) reused.push_back(run(j, true));
  for (const auto& j : jobs) fresh.push_back(run(j, false));
  for (std::size_t i = 0; i < jobs.size(); ++i) {
    const TriaxialResult &a = reused[i], &b = fresh[i];
    INFO(jobs[i].name << ": reused " << a.status << " (" << a.message << "), fresh " << b.status << " (" << b.message << ")");
    CHECK(a.status == b.status);
    CHECK(a.ok() == jobs[i].breaks.empty());
    CHECK_FALSE(b.worker_reused);
    if (!a.ok()) {
      CHECK(a.message.substr(0, 40) == b.message.substr(0, 40));
      continue;
    }
    CHECK(a.curve.axial_strain == b.curve.axial_strain);
    CHECK(a.curve.axial_stress_Pa == b.curve.axial_stress_Pa);
    CHECK(a.curve.lateral_stress_Pa == b.curve.lateral_stress_Pa);
    CHECK(a.curve.volumetric_strain == b.curve.volumetric_strain);
    CHECK(a.packing_fraction == b.packing_fraction);
    CHECK(a.youngs_modulus_Pa == b.youngs_modulus_Pa);
    CHECK(a.steps == b.steps);
  }
  // The same job at the start and at the end of the sequence: the same curve.
  CHECK(reused.back().curve.axial_stress_Pa == reused.front().curve.axial_stress_Pa);
  // One worker ran the first four jobs (a LIGGGHTS-side failure keeps it); the deck error
  // ended it, the timeout killed its successor, and each time the next job got a new one.
  CHECK(reused[0].worker_run == 1);
  CHECK(reused[1].worker_run == 2);
  CHECK(reused[3].worker_run == 4);
  CHECK(reused[3].worker_reused);
  CHECK(reused[4].message.find("nonexistent_style") != std::string::npos);
  CHECK(reused[5].worker_run == 1);
  CHECK(reused[6].message.find("timed out") != std::string::npos);
  CHECK(reused[7].worker_run == 1);
  CHECK(reused[0].worker_start_core_seconds > 0.0);
  CHECK(reused[1].worker_start_core_seconds == 0.0);
  CHECK(reused[2].message.find("consolidation") != std::string::npos);
}

TEST_CASE("consecutive small packings of the four stock shapes at 40, 85 and 170 kPa all consolidate or are regenerated", "[dem]") {
  // The CI version of the 504-packing benchmark (scripts/bench/dem/packings.py): 4 shapes x
  // 3 pressures x 2 seeds, packing only, the smallest samples the cell allows (8 seeds took
  // 20 min of CI on 2 cores). None may be lost: a packing that cannot be consolidated is
  // regenerated with the next derived seed and listed in rejected_packings.
  struct Shape {
    std::string name;
    int clumps;
  };
  const std::vector<Shape> shapes{{"sphere", 250}, {"rod2", 100}, {"rod3", 130}, {"tri", 64}};
  int runs = 0, regenerated = 0;
  std::vector<std::string> rejections;
  for (const auto& shape : shapes)
    for (double p0 : {40e3, 85e3, 170e3})
      for (std::uint64_t seed = 1; seed <= 2; ++seed) {
        TriaxialProtocol p = quick_protocol(shape.clumps, 0.001);
        p.loading.confining_pressure_Pa = p0;
        p.loading.stop_after = "packing";
        RunOptions o;
        o.run_dir = dem_run_dir("packings_" + shape.name + "_" + std::to_string(static_cast<int>(p0 / 1e3)) + "_" +
                                std::to_string(seed));
        const TriaxialResult r = run_triaxial(Particle::from_shape(shape.name), p, seed, o);
        ++runs;
        INFO(shape.name << " at " << p0 << " Pa, seed " << seed << ": " << r.message);
        CHECK(r.ok());
        CHECK(r.consolidation_stress_error < 0.02);
        CHECK(static_cast<int>(r.rejected_packings.size()) == r.packing_attempts - 1);
        if (r.packing_attempts > 1) ++regenerated;
        for (const auto& why : r.rejected_packings) rejections.push_back(shape.name + " " + std::to_string(p0) + ": " + why);
      }
  std::string list;
  for (const auto& r : rejections) list += "\n  " + r;
  INFO(runs << " packings, " << regenerated << " regenerated:" << list);
  CHECK(runs == 24);
  CHECK(regenerated <= 3);  // regeneration is the exception
}
