// The built-in effect library (liggghts_templates/effects/) as the LIGGGHTS simulator applies
// it: every effect loads, is off at its default, changes what it says it touches, renders
// into a valid deck; the Hertz conversion reproduces the linear stiffness at its reference.
// No LIGGGHTS run here (unit); the engine runs are in test_liggghts_dem.cpp.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>

#include "granevo/calibration/effect_fragment.hpp"
#include "granevo/calibration/liggghts_simulator.hpp"
#include "granevo/dem/deck.hpp"
#include "granevo/dem/triaxial.hpp"
#include "granevo/error.hpp"
#include "granevo/geometry/shapes.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
using namespace granevo::calibration;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

Experiment trimer_experiment(double pressure = 85e3) {
  Experiment e;
  e.id = "tri_p085k";
  e.shape = geometry::build_cluster(geometry::named_shape("tri"), 0.0025);
  e.confining_pressure_Pa = pressure;
  e.n_particles = 64;
  e.strain_rate_per_s = 1.0;
  e.file = "tri.csv";
  e.curve.axial_strain = {0.0, 0.01, 0.02};
  e.curve.axial_stress_Pa = {pressure, pressure, pressure};
  return e;
}

LiggghtsSimulator simulator(const std::vector<fs::path>& user = {}) {
  LiggghtsSimulatorOptions o;
  o.work_dir = fs::temp_directory_path() / "granevo_unused";
  return LiggghtsSimulator(load_effect_library(user), o);
}

// A value a third of the way between the bounds (in the search's own scale), or two thirds
// where a third is the off value (packing_friction: 0.1 of 0-0.3).
double third(const EffectParameter& p) {
  auto at = [&](double f) {
    return p.scale == ParameterScale::Log ? p.lower * std::pow(p.upper / p.lower, f) : p.lower + (p.upper - p.lower) * f;
  };
  return std::abs(at(1.0 / 3.0) - p.default_value) < 1e-9 * (p.upper - p.lower) ? at(2.0 / 3.0) : at(1.0 / 3.0);
}

}  // namespace

TEST_CASE("effect fragments know exactly the deck's hooks", "[unit][calibration]") {
  CHECK(calibration::fragment_hooks() == dem::deck_hooks());
}

TEST_CASE("the built-in effect library holds the effects issues 6 and 15 ask for, each documented", "[unit][calibration]") {
  const EffectLibrary lib = load_effect_library();
  CHECK(lib.effects().size() >= 13);
  for (const char* name : {"rolling_resistance", "hertz", "friction", "tangential_stiffness_ratio", "cohesion", "damping",
                           "platen_friction", "polydispersity", "capillary", "adhesion", "elastic_plastic",
                           "packing_friction", "contact_stiffness"}) {
    INFO(name);
    REQUIRE(lib.contains(name));
    const EffectDescription& e = lib.get(name);
    CHECK(e.description.size() > 80);
    CHECK_FALSE(e.signatures.empty());
    CHECK_FALSE(e.touches.empty());
    REQUIRE(e.parameters.size() == 1);
    const EffectParameter& p = e.parameters[0];
    CHECK_FALSE(p.unit.empty());
    CHECK_FALSE(p.description.empty());
    CHECK(p.lower < p.upper);
    CHECK((p.limit_min || p.limit_max));  // every built-in states where its parameter is physical
    for (const auto& c : e.constants) {
      CHECK_FALSE(c.unit.empty());
      CHECK(c.description.size() > 40);
    }
    (void)load_fragment(e);  // parses and agrees with the description
  }
  CHECK(builtin_effects_folder().filename() == "effects");
}

TEST_CASE("every built-in effect is off at its default and changes only what it touches", "[unit][calibration]") {
  LiggghtsSimulator sim = simulator();
  const Experiment x = trimer_experiment();
  const ModelSpec base;
  const dem::TriaxialProtocol p0 = sim.protocol_for(x, base);
  CHECK(p0.particles.count == 64);
  CHECK(p0.loading.confining_pressure_Pa == 85e3);
  CHECK(p0.loading.final_strain == Approx(0.02 * 1.02));
  const json j0 = p0.to_json();
  for (const auto& e : sim.library().effects()) {
    INFO(e.name);
    // At the default (the protocol's own value for default_from parameters) the model is the base.
    const EffectDescription bound = bind_protocol_defaults(e, j0);
    const ModelSpec off = base.with({e.name, {{e.parameters[0].name, bound.parameters[0].default_value}}});
    CHECK(sim.protocol_for(x, off).to_json() == j0);
    // Switched on, the protocol changes, at the keys the description lists.
    const ModelSpec on = base.with({e.name, {{e.parameters[0].name, third(e.parameters[0])}}});
    const dem::TriaxialProtocol p1 = sim.protocol_for(x, on);
    const json j1 = p1.to_json();
    CHECK(j1 != j0);
    for (const auto& [key, value] : numeric_leaves(j1)) {
      const auto before = numeric_leaves(j0);
      if (before.count(key) && before.at(key) == value) continue;
      bool listed = false;
      for (const auto& t : e.touches) listed = listed || key.rfind(t, 0) == 0;
      CHECK(listed);
      if (!listed) WARN(e.name << " changed " << key << " without listing it in touches");
    }
    // The engine accepts it and the deck renders (no LIGGGHTS run).
    const dem::Particle particle = LiggghtsSimulator::particle_for(x);
    CHECK_NOTHROW(dem::check_triaxial_input(particle, p1));
    const dem::CellDesign cell = dem::design_cell(p1, particle);
    const dem::Deck deck = dem::render_triaxial_deck(dem::default_triaxial_template(), "triaxial.in.template",
                                                     {p1, particle, cell, dem::derive_seeds(1, 0), "/tmp/run"});
    CHECK(deck.stages.size() == 7);
  }
}

TEST_CASE("built-in effects translate their parameters into the engine's terms", "[unit][calibration]") {
  LiggghtsSimulator sim = simulator();
  const Experiment x = trimer_experiment();
  const dem::TriaxialProtocol stock = sim.protocol_for(x, {});

  const dem::TriaxialProtocol f = sim.protocol_for(x, ModelSpec{}.with({"friction", {{"coefficient", 0.5}}}));
  CHECK(f.contact.friction == 0.5);
  CHECK(f.packing.friction == stock.packing.friction);  // the packing is generated as before

  const dem::TriaxialProtocol r = sim.protocol_for(x, ModelSpec{}.with({"rolling_resistance", {{"coefficient", 0.2}}}));
  CHECK(r.contact.rolling_model == "epsd2");
  CHECK(r.contact.properties.at("coefficientRollingFriction").grain == 0.2);
  CHECK(r.contact.properties.at("coefficientRollingFriction").lateral_wall == 0.0);

  const dem::TriaxialProtocol c = sim.protocol_for(x, ModelSpec{}.with({"cohesion", {{"energy_density_J_per_m3", 1e7}}}));
  CHECK(c.contact.cohesion_model == "sjkr");
  CHECK(c.contact.properties.at("cohesionEnergyDensity").grain == 1e7);
  CHECK(c.contact.properties.at("cohesionEnergyDensity").platen == 0.0);

  const dem::TriaxialProtocol d = sim.protocol_for(x, ModelSpec{}.with({"polydispersity", {{"spread", 0.2}}}));
  REQUIRE(d.particles.size_distribution.size() == 3);
  CHECK(d.particles.size_distribution[0].scale == Approx(0.8));
  CHECK(d.particles.size_distribution[2].scale == Approx(1.2));
  CHECK(d.numerics.timestep_fraction == Approx(stock.numerics.timestep_fraction * std::pow(0.8, 1.5)));

  CHECK(sim.protocol_for(x, ModelSpec{}.with({"platen_friction", {{"coefficient", 0.0}}})).walls.platen_friction == 0.0);
  CHECK(sim.protocol_for(x, ModelSpec{}.with({"damping", {{"ratio", 0.6}}})).contact.damping_ratio == 0.6);
  const dem::TriaxialProtocol kt = sim.protocol_for(x, ModelSpec{}.with({"tangential_stiffness_ratio", {{"ratio", 1.0}}}));
  CHECK(kt.contact.tangential_stiffness_ratio == 1.0);
  CHECK(kt.numerics.timestep_fraction == Approx(stock.numerics.timestep_fraction / std::sqrt(3.5)));

  // Hertz: at the reference overlap the Hertzian stiffness and damping equal the linear ones.
  const double match = 85e3;
  const dem::TriaxialProtocol h = sim.protocol_for(x, ModelSpec{}.with({"hertz", {{"match_pressure_Pa", match}}}));
  CHECK(h.contact.normal_model == "hertz/stiffness");
  const double R = stock.particles.sphere_radius_m, kn = stock.normal_stiffness_N_per_m();
  const double delta_ref = match * 4 * R * R / kn;
  CHECK(h.contact.properties.at("kn").grain * std::sqrt(0.5 * R * delta_ref) == Approx(kn));
  CHECK(h.contact.properties.at("kn").platen * std::sqrt(R * delta_ref) == Approx(kn * stock.walls.stiffness_factor));
  CHECK(h.contact.properties.at("kt").grain * std::sqrt(0.5 * R * delta_ref) == Approx(stock.tangential_stiffness_N_per_m()));
  const double clump_mass = 3 * stock.sphere_mass_kg() / std::pow(stock.packing.initial_radius_fraction, 3);
  CHECK(h.contact.properties.at("gamman").grain * 0.5 * clump_mass * std::sqrt(0.5 * R * delta_ref) ==
        Approx(stock.damping_Ns_per_m()));
  CHECK(h.numerics.timestep_fraction < stock.numerics.timestep_fraction);
  // The mean contact (force p d^2) at the match pressure overlaps by delta_ref, a small fraction of R.
  CHECK(delta_ref / R < 0.01);
}

TEST_CASE("capillary bridges: washino/capillary/viscous with the liquid, dry walls and a rupture cut-off", "[unit][calibration]") {
  LiggghtsSimulator sim = simulator();
  const Experiment x = trimer_experiment(5e3);
  const dem::TriaxialProtocol stock = sim.protocol_for(x, {});
  const dem::TriaxialProtocol c = sim.protocol_for(
      x, ModelSpec{}.with({"capillary", {{"surface_tension_N_per_m", 0.072}, {"contact_angle_deg", 20.0}}}));
  CHECK(c.contact.cohesion_model == "washino/capillary/viscous");
  CHECK(c.contact.normal_model == stock.contact.normal_model);  // the stock springs stay
  // Packed dry (surface tension 0 in the deck's setup), wetted at the after_packing hook.
  CHECK(c.contact.properties.at("surfaceTension").raw == "scalar 0");
  REQUIRE(c.deck.fragments.size() == 1);
  CHECK(c.deck.fragments[0].hook == "after_packing");
  CHECK_THAT(c.deck.fragments[0].text, Catch::Contains("fix             prop_surfaceTension all property/global surfaceTension scalar 0.072"));
  CHECK(c.contact.properties.at("surfaceLiquidContentInitial").raw == "scalar 0.01");
  // Grain-wall mean contact angle (20 + 160) / 2 = 90 degrees: no bridge force at a wall contact.
  CHECK(c.contact.properties.at("contactAngle").raw == "peratomtype 20 160 160");
  CHECK(c.contact.properties.at("fluidViscosity").raw == "scalar 0");
  // The bridge (5 % of two spheres' 1 % liquid) ruptures at (1 + theta/2) V^(1/3); the cut-off is 20 % beyond.
  const double R = 0.0025, V = 0.05 * 2 * 0.01 * 4.0 / 3.0 * M_PI * R * R * R;
  const double gap = (1 + 0.5 * 20 * M_PI / 180) * std::cbrt(V);
  const std::string max = c.contact.properties.at("maxSeparationDistanceRatio").raw;
  CHECK(std::stod(max.substr(7)) == Approx(1 + 1.2 * gap / (2 * R)));
  CHECK(gap / R == Approx(0.186).margin(0.005));
  // The LIGGGHTS pull at contact, 2 pi R* gamma cos(theta) with R* = R / 2: 0.53 mN here, 0.57 mN at theta 0.
  CHECK(2 * M_PI * (R / 2) * 0.072 * std::cos(20 * M_PI / 180) == Approx(5.31e-4).epsilon(0.01));
  // Off: dry, whatever the constants say.
  CHECK(sim.protocol_for(x, ModelSpec{}.with({"capillary", {{"surface_tension_N_per_m", 0.0}, {"liquid_content", 0.05}}}))
            .to_json() == stock.to_json());
}

TEST_CASE("adhesion and elastic_plastic: one LIGGGHTS model with the stock stiffness, friction and damping", "[unit][calibration]") {
  LiggghtsSimulator sim = simulator();
  const Experiment x = trimer_experiment();
  const dem::TriaxialProtocol stock = sim.protocol_for(x, {});
  const dem::TriaxialProtocol a = sim.protocol_for(x, ModelSpec{}.with({"adhesion", {{"pull_off_force_N", 0.05}}}));
  const dem::TriaxialProtocol p = sim.protocol_for(x, ModelSpec{}.with({"elastic_plastic", {{"unloading_stiffness_ratio", 4.0}}}));
  for (const dem::TriaxialProtocol* q : {&a, &p}) {
    CHECK(q->contact.normal_model == "edinburgh/stiffness");
    CHECK(q->contact.tangential_model == "tan_luding");
    const auto& props = q->contact.properties;
    const double kn = stock.normal_stiffness_N_per_m(), kw = stock.walls.stiffness_factor;
    CHECK(props.at("LoadingStiffness").grain == Approx(kn));
    CHECK(props.at("LoadingStiffness").platen == Approx(kw * kn));
    // tan_luding's k_t = coeffFrictionStiffness x k_n: the protocol's ratio.
    CHECK(props.at("coeffFrictionStiffness").grain == Approx(stock.contact.tangential_stiffness_ratio));
    // The restitution gives LIGGGHTS' gamma_n = sqrt(4 m* k / (1 + (pi / ln e)^2)) = the stock damping,
    // with m* the per-atom masses LIGGGHTS holds for this clump (grain pairs m/2, walls m).
    const double m = 3 * stock.sphere_mass_kg() / std::pow(stock.packing.initial_radius_fraction, 3);
    auto gamma = [](double meff, double k, double e) { return std::sqrt(4 * meff * k / (1 + std::pow(M_PI / std::log(e), 2))); };
    CHECK(gamma(0.5 * m, kn, props.at("coefficientRestitution").grain) == Approx(stock.damping_Ns_per_m()));
    CHECK(gamma(m, kw * kn, props.at("coefficientRestitution").lateral_wall) ==
          Approx(stock.walls.damping_factor * stock.damping_Ns_per_m()));
    CHECK(props.at("coefficientRestitution").grain > 0.05);
    CHECK(props.at("coefficientRestitution").grain < 1.0);
  }
  // Packed without adhesion; the grain-grain pull-off force comes at the after_packing hook.
  CHECK(a.contact.properties.at("pullOffForce").grain == 0.0);
  REQUIRE(a.deck.fragments.size() == 1);
  CHECK(a.deck.fragments[0].hook == "after_packing");
  CHECK_THAT(a.deck.fragments[0].text, Catch::Contains("property/global pullOffForce peratomtypepair 3 -0.05 0 0 0 0 0 0 0 0"));
  CHECK(a.contact.properties.at("UnloadingStiffness").grain == 1.0);
  CHECK(a.numerics.timestep_fraction == stock.numerics.timestep_fraction);
  CHECK(p.contact.properties.at("UnloadingStiffness").grain == 4.0);
  CHECK(p.contact.properties.at("pullOffForce").grain == 0.0);
  CHECK(p.numerics.timestep_fraction == Approx(stock.numerics.timestep_fraction / 2));
  // The two fragments share their base lines: apart from each one's own property (and the time
  // step) the protocols agree, so a change to one fragment's copy fails here.
  json ja = a.to_json(), jp = p.to_json();
  for (json* j : {&ja, &jp}) {
    (*j)["contact"]["properties"].erase("pullOffForce");
    (*j)["contact"]["properties"].erase("UnloadingStiffness");
    (*j)["numerics"].erase("timestep_fraction");
    (*j)["deck"].erase("fragments");
  }
  CHECK(ja == jp);
  // Together, in either order, each keeps the other's property.
  for (bool adhesion_first : {true, false}) {
    ModelSpec m;
    if (adhesion_first) m = m.with({"adhesion", {{"pull_off_force_N", 0.05}}}).with({"elastic_plastic", {{"unloading_stiffness_ratio", 4.0}}});
    else m = m.with({"elastic_plastic", {{"unloading_stiffness_ratio", 4.0}}}).with({"adhesion", {{"pull_off_force_N", 0.05}}});
    const dem::TriaxialProtocol both = sim.protocol_for(x, m);
    REQUIRE(both.deck.fragments.size() == 1);
    CHECK_THAT(both.deck.fragments[0].text, Catch::Contains("pullOffForce peratomtypepair 3 -0.05 "));
    CHECK(both.contact.properties.at("UnloadingStiffness").grain == 4.0);
    CHECK(both.numerics.timestep_fraction == Approx(stock.numerics.timestep_fraction / 2));
  }
  // Contact stiffness and membrane friction.
  const dem::TriaxialProtocol k = sim.protocol_for(x, ModelSpec{}.with({"contact_stiffness", {{"yield_stress_Pa", 2.8e8}}}));
  CHECK(k.normal_stiffness_N_per_m() == Approx(4 * stock.normal_stiffness_N_per_m()));
  CHECK(k.timestep() == Approx(stock.timestep() / 2));
  // Packing friction: the packing's friction only (the compression keeps contact.friction).
  const dem::TriaxialProtocol pf = sim.protocol_for(x, ModelSpec{}.with({"packing_friction", {{"coefficient", 0.25}}}));
  CHECK(pf.packing.friction == 0.25);
  CHECK(pf.contact.friction == stock.contact.friction);
  // Kinetic friction (an example user effect): tan_luding's mu_k / mu_s on the same base.
  LiggghtsSimulator user = simulator({fs::path(GRANEVO_SOURCE_DIR) / "examples/effects/kinetic_friction"});
  const dem::TriaxialProtocol kf = user.protocol_for(x, ModelSpec{}.with({"kinetic_friction", {{"ratio", 0.7}}}));
  CHECK(kf.contact.tangential_model == "tan_luding");
  // Packed with one coefficient; mu_k / mu_s at the after_packing hook.
  CHECK(kf.contact.properties.at("FluidViscosity").grain == 1.0);
  REQUIRE(kf.deck.fragments.size() == 1);
  CHECK_THAT(kf.deck.fragments[0].text, Catch::Contains("property/global FluidViscosity peratomtypepair 3 0.7 0.7 0.7"));
  CHECK(kf.contact.properties.at("UnloadingStiffness").grain == 1.0);
  json jk = kf.to_json();
  jk["contact"]["properties"].erase("FluidViscosity");
  jk["contact"]["properties"].erase("UnloadingStiffness");
  jk["contact"]["properties"].erase("pullOffForce");
  jk["numerics"].erase("timestep_fraction");
  jk["deck"].erase("fragments");
  json ja2 = a.to_json();
  for (const char* k : {"FluidViscosity", "UnloadingStiffness", "pullOffForce"}) ja2["contact"]["properties"].erase(k);
  ja2["numerics"].erase("timestep_fraction");
  ja2["deck"].erase("fragments");
  CHECK(jk == ja2);
  const dem::TriaxialProtocol all3 = user.protocol_for(
      x, ModelSpec{}.with({"kinetic_friction", {{"ratio", 0.7}}}).with({"elastic_plastic", {{"unloading_stiffness_ratio", 2.0}}}).with({"adhesion", {{"pull_off_force_N", 0.05}}}));
  CHECK(all3.contact.properties.at("UnloadingStiffness").grain == 2.0);
  CHECK(all3.deck.fragments.size() == 2);  // kinetic friction's and adhesion's hooks
}

TEST_CASE("a user effect folder adds effects without recompiling, hook text included", "[unit][calibration]") {
  const fs::path dir = fs::path(GRANEVO_SOURCE_DIR) / "tests/data/effects_user";
  LiggghtsSimulator sim = simulator({dir});
  REQUIRE(sim.library().contains("gravity"));
  const Experiment x = trimer_experiment();
  const dem::TriaxialProtocol p = sim.protocol_for(x, ModelSpec{}.with({"gravity", {{"acceleration_m_per_s2", 9.81}}}));
  REQUIRE(p.deck.fragments.size() == 1);
  CHECK(p.deck.fragments[0].hook == "after_packing");
  CHECK_THAT(p.deck.fragments[0].text, Catch::Contains("fix granevo_gravity all gravity 9.81 vector 0 0 -1"));
  const dem::Particle particle = LiggghtsSimulator::particle_for(x);
  const dem::Deck deck = dem::render_triaxial_deck(dem::default_triaxial_template(), "t",
                                                   {p, particle, dem::design_cell(p, particle), dem::derive_seeds(1, 0), "/tmp/r"});
  CHECK_THAT(deck.stage("packed")->text, Catch::Contains("fix granevo_gravity all gravity 9.81"));
  // An effect the library lacks, and a parameter outside its bounds, name the model key.
  CHECK_THROWS_WITH(sim.protocol_for(x, ModelSpec{}.with({"magic", {}})),
                    Catch::Contains("model.effects[0].name") && Catch::Contains("\"magic\""));
  CHECK_THROWS_WITH(sim.protocol_for(x, ModelSpec{}.with({"friction", {{"coefficient", 3.0}}})),
                    Catch::Contains("model.effects[0].parameters.coefficient") && Catch::Contains("got 3"));
}

TEST_CASE("DEM curves become loading-branch calibration curves", "[unit][calibration]") {
  const Curve c = loading_curve({0.0, 0.001, 0.002, 0.0015, 0.002, 0.003}, {1, 2, 3, 2.5, 3.1, 4},
                                {0, 1e-4, 2e-4, 1.5e-4, 2e-4, 3e-4}, {0, 0, 0, 1, 2, 0});
  CHECK(c.axial_strain == std::vector<double>{0.0, 0.001, 0.002, 0.003});
  CHECK(c.axial_stress_Pa == std::vector<double>{1, 2, 3, 4});
  CHECK(c.volumetric_strain.size() == 4);
}
