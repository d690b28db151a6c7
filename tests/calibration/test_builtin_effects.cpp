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

// A value a third of the way between the bounds (in the search's own scale).
double third(const EffectParameter& p) {
  return p.scale == ParameterScale::Log ? p.lower * std::pow(p.upper / p.lower, 1.0 / 3.0) : p.lower + (p.upper - p.lower) / 3.0;
}

}  // namespace

TEST_CASE("effect fragments know exactly the deck's hooks", "[unit][calibration]") {
  CHECK(calibration::fragment_hooks() == dem::deck_hooks());
}

TEST_CASE("the built-in effect library holds the effects issue 6 asks for, each documented", "[unit][calibration]") {
  const EffectLibrary lib = load_effect_library();
  for (const char* name : {"rolling_resistance", "hertz", "friction", "tangential_stiffness_ratio", "cohesion", "damping",
                           "platen_friction", "polydispersity"}) {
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
