// The cost model of triaxial runs (unit: no engine run).
#include <catch2/catch.hpp>

#include "granevo/dem/deck.hpp"

#include "granevo/runs/cost_model.hpp"
#include "granevo/runs/triaxial_job.hpp"

using namespace granevo;
using namespace granevo::runs;

namespace {

MachineFigures figures(double us, double fixed, double us_per_step = 0.0) {
  MachineFigures m;
  m.microseconds_per_sphere_step = us;
  m.microseconds_per_step = us_per_step;
  m.fixed_core_seconds = fixed;
  return m;
}

dem::TriaxialResult finished(const dem::TriaxialProtocol& p, const dem::Particle& particle, long long consolidate_steps,
                             double core_seconds) {
  dem::TriaxialResult r;
  r.status = "ok";
  r.spheres = p.particles.count * particle.spheres();
  r.stages = {{"insert", 0.1, 0.1, 10},
              {"grow", 0.0, 0.0, p.packing.growth_steps},
              {"consolidate", 0.0, 0.0, consolidate_steps},
              {"shear", 0.0, 0.0, std::llround(p.loading.final_strain / p.loading.strain_rate_per_s / p.timestep())}};
  r.core_seconds = core_seconds;
  return r;
}

}  // namespace

TEST_CASE("the cost of a run is spheres x steps x the cost per sphere-step plus a fixed part", "[unit][runs]") {
  const CostModel model(figures(0.3, 0.5));
  const auto tri = dem::Particle::from_shape("tri");
  dem::TriaxialProtocol p;
  p.particles.count = 200;
  const StepEstimate s = model.steps(tri, p);
  const double dt = p.timestep();
  CHECK(s.grow == p.packing.growth_steps);
  CHECK(s.consolidate == Approx(CostModel::kPriorConsolidationTime_s / dt));
  // Compression: the strain travelled at the platen speed of the rate rule over the expected
  // consolidated height (platen-speed rule: the same speed for every sample size).
  const double h0 = dem::design_cell(p, tri).final_height_m;
  CHECK(s.shear == Approx((0.04 + 0.5 * p.loading.ramp_strain) / (p.platen_speed_m_per_s(h0) / h0 * dt)));
  dem::TriaxialProtocol own = p;
  own.loading.rate_rule = dem::RateRule::StrainRate;
  CHECK(model.steps(tri, own).shear == Approx((0.04 + 0.5 * p.loading.ramp_strain) / (p.loading.strain_rate_per_s * dt)));
  dem::TriaxialProtocol packing_only = p;
  packing_only.loading.stop_after = "packing";
  CHECK(model.steps(tri, packing_only).shear == 0.0);
  const CostPrediction one = model.predict(tri, p);
  CHECK(one.core_seconds == Approx(0.5 + 0.3e-6 * 600 * s.total()));
  CHECK(one.wall_seconds == one.core_seconds);
  // Twice the clumps: twice the spheres per step (and a taller sample: more compression
  // steps at the same platen speed); a quarter of the strain: less shear.
  dem::TriaxialProtocol q = p;
  q.particles.count = 400;
  CHECK(model.predict(tri, q).core_seconds - 0.5 == Approx(0.3e-6 * 1200 * model.steps(tri, q).total()));
  CHECK(model.steps(tri, q).shear > s.shear);
  q = p;
  q.loading.final_strain = 0.01;
  CHECK(model.predict(tri, q).core_seconds < one.core_seconds);
  // A sphere has a third of a trimer's spheres.
  CHECK(model.predict(dem::Particle::from_shape("sphere"), p).core_seconds < one.core_seconds);
  // The walls' cost per step comes on top, whatever the packing size.
  const CostModel walls(figures(0.3, 0.5, 40.0));
  CHECK(walls.predict(tri, p).core_seconds == Approx(one.core_seconds + 40e-6 * s.total()));
  // Figures round-trip through the cache file's JSON.
  const MachineFigures back = MachineFigures::from_json(figures(0.3, 0.5, 40.0).to_json());
  CHECK(back.microseconds_per_step == 40.0);
  CHECK(back.microseconds_per_sphere_step == 0.3);
  CHECK(back.to_json()["version"] == MachineFigures::kVersion);
}

TEST_CASE("the wall time of a batch is the dynamic schedule's makespan", "[unit][runs]") {
  CHECK(CostModel::schedule_wall_seconds({4, 4, 4, 4}, 2) == 8.0);
  CHECK(CostModel::schedule_wall_seconds({4, 4, 4, 4}, 8) == 4.0);
  CHECK(CostModel::schedule_wall_seconds({10, 1, 1, 1, 1}, 2) == 10.0);
  CHECK(CostModel::schedule_wall_seconds({1, 1, 1, 1, 10}, 2) == 12.0);  // handed out in order
  CHECK(CostModel::schedule_wall_seconds({}, 4) == 0.0);
  const CostModel model(figures(0.3, 0.5));
  const auto tri = dem::Particle::from_shape("tri");
  dem::TriaxialProtocol p;
  const auto one = model.predict(tri, p);
  const auto four = model.predict({{tri, p}, {tri, p}, {tri, p}, {tri, p}}, 2);
  CHECK(four.runs == 4);
  CHECK(four.core_seconds == Approx(4 * one.core_seconds));
  CHECK(four.wall_seconds == Approx(2 * one.core_seconds));
}

TEST_CASE("finished runs teach the model their consolidation time and a core-time correction", "[unit][runs]") {
  CostModel model(figures(0.3, 0.5));
  const auto tri = dem::Particle::from_shape("tri");
  const auto rod = dem::Particle::from_shape("rod3");
  dem::TriaxialProtocol p;
  p.particles.count = 100;
  CHECK(model.correction() == 1.0);
  // This kind took 3x the prior consolidation time and the machine ran 1.5x slower than its figures.
  const long long consolidate = std::llround(3 * CostModel::kPriorConsolidationTime_s / p.timestep());
  for (int i = 0; i < 8; ++i) {
    dem::TriaxialResult r = finished(p, tri, consolidate, 1.0);
    StepEstimate seen{static_cast<double>(p.packing.growth_steps), static_cast<double>(consolidate),
                      static_cast<double>(r.stages[3].steps)};
    r.core_seconds = 1.5 * (0.5 + 0.3e-6 * 300 * seen.total());
    model.observe(tri, p, r);
  }
  CHECK(model.observations() == 8);
  CHECK(model.steps(tri, p).consolidate == Approx(consolidate).epsilon(1e-9));
  // Shrunk towards 1 by two pseudo-observations: exp(8 ln 1.5 / 10).
  CHECK(model.correction() == Approx(std::exp(0.8 * std::log(1.5))));
  // Another kind not seen yet: the overall consolidation time.
  CHECK(model.steps(rod, p).consolidate == Approx(consolidate).epsilon(1e-9));
  // A failed run or one refused before the engine ran teaches nothing about consolidation.
  dem::TriaxialResult refused;
  model.observe(tri, p, refused);
  CHECK(model.observations() == 8);
}

TEST_CASE("a triaxial job's identity is its protocol, particle and seed, not where it runs", "[unit][runs]") {
  const auto tri = dem::Particle::from_shape("tri");
  dem::TriaxialProtocol p;
  TriaxialRun a{tri, p, 11, "/tmp/a", 10.0, {}, true};
  TriaxialRun b{tri, p, 11, "/elsewhere/b", 0.0, "/usr/bin/w", false};
  CHECK(a.id() == b.id());
  TriaxialRun c = a;
  c.seed = 12;
  CHECK(c.id() != a.id());
  TriaxialRun d = a;
  d.protocol.contact.friction = 0.3;
  CHECK(d.id() != a.id());
  const TriaxialRun back = TriaxialRun::from_json(b.to_json());
  CHECK(back.id() == b.id());
  CHECK(back.run_dir == b.run_dir);
  CHECK(back.worker == b.worker);
  CHECK_FALSE(back.keep_files);
  CHECK(a.job("tri seed 11").id == a.id());
  CHECK_THROWS_WITH(TriaxialRun::from_json({{"seed", 1}}, "job x"), Catch::StartsWith("job x: not a triaxial job"));
}

TEST_CASE("failures are classified: a bad packing gets another seed, bad input does not", "[unit][runs]") {
  CHECK(classify_failure("") == FailureKind::None);
  CHECK(classify_failure("the confining stress was not reached within consolidation.max_time_s = 0.2 s: ...") ==
        FailureKind::Packing);
  CHECK(classify_failure("no clean packing in 3 attempts; last: 12 interlocked clumps") == FailureKind::Packing);
  CHECK(classify_failure("the platen forces disagree by 0.2 on average during the compression") == FailureKind::Packing);
  CHECK(classify_failure("invalid input: protocol.particles.count: must be ...") == FailureKind::Input);
  CHECK(classify_failure("ERROR: Illegal fix command (deck line 40)") == FailureKind::Engine);
  CHECK(classify_failure("timed out") == FailureKind::Engine);
}
