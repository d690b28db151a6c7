#include <catch2/catch.hpp>
#include <cmath>

#include "granevo/dem/protocol.hpp"
#include "granevo/error.hpp"

using namespace granevo::dem;
using nlohmann::json;

namespace {
std::string error_of(const json& j) {
  try {
    (void)TriaxialProtocol::from_json(j);
  } catch (const granevo::InputError& e) {
    return e.what();
  }
  return "no error";
}
}  // namespace

TEST_CASE("default protocol is the paper's and validates", "[unit]") {
  const TriaxialProtocol p;
  REQUIRE_NOTHROW(p.validate());
  // k_n = 2 pi sigma_y R with sigma_y = 70 MPa, R = 2.5 mm; k_t = k_n / 5.
  CHECK(p.normal_stiffness_N_per_m() == Approx(2 * M_PI * 70e6 * 2.5e-3));
  CHECK(p.normal_stiffness_N_per_m() == Approx(1.0996e6).epsilon(1e-4));
  CHECK(p.tangential_stiffness_N_per_m() == Approx(p.normal_stiffness_N_per_m() / 5));
  CHECK(p.contact.friction == 0.25);
  CHECK(p.particles.density_kg_per_m3 == 1200);
  CHECK(p.loading.confining_pressure_Pa == 85e3);
  CHECK(p.loading.final_strain == 0.04);
  CHECK(p.analysis.window_strain == 0.0025);
  // sqrt(m / k_n) = 8.45 us for a 2.5 mm sphere of density 1200.
  CHECK(std::sqrt(p.sphere_mass_kg() / p.normal_stiffness_N_per_m()) == Approx(8.45e-6).epsilon(1e-3));
  // I = rate d sqrt(rho / p) = 1 x 5e-3 x sqrt(1200 / 85e3) (at the reference height).
  CHECK(p.inertial_number() == Approx(5e-3 * std::sqrt(1200.0 / 85e3)));
}

TEST_CASE("the fitness protocol is the default one compressed to 0.3 %", "[unit]") {
  const TriaxialProtocol f = TriaxialProtocol::fitness();
  REQUIRE_NOTHROW(f.validate());
  CHECK(f.loading.final_strain == 0.003);
  CHECK(f.analysis.estimator == ModulusEstimator::SmallStrainSlope);
  CHECK(f.analysis.small_strain_window == 0.001);
  CHECK(f.loading.confining_pressure_Pa == TriaxialProtocol{}.loading.confining_pressure_Pa);
}

TEST_CASE("protocol JSON round trip", "[unit]") {
  TriaxialProtocol p;
  p.particles.count = 123;
  p.particles.size_distribution = {{0.9, 0.5}, {1.1, 0.5}};
  p.contact.rolling_model = "epsd2";
  p.contact.properties["coefficientRollingFriction"] = PropertyValue::all(0.1);
  p.contact.properties["characteristicVelocity"] = PropertyValue{0, 0, 0, "scalar 2.0"};
  p.contact.normal_stiffness_N_per_m = 5e5;
  p.packing.friction = 0.1;
  p.loading.unload_reload.enabled = true;
  p.analysis.estimator = ModulusEstimator::Hyperbolic;
  p.deck.fragments.push_back({"before_shear", "print hello"});
  const json j = p.to_json();
  const TriaxialProtocol q = TriaxialProtocol::from_json(j);
  CHECK(q.to_json() == j);
  CHECK(q.particles.size_distribution[1].scale == 1.1);
  CHECK(q.contact.properties.at("characteristicVelocity").raw == "scalar 2.0");
  CHECK(*q.packing.friction == 0.1);
  // A partial protocol fills the rest with the defaults.
  const TriaxialProtocol r = TriaxialProtocol::from_json({{"loading", {{"confining_pressure_Pa", 40e3}}}});
  CHECK(r.loading.confining_pressure_Pa == 40e3);
  CHECK(r.loading.final_strain == 0.04);
}

TEST_CASE("protocol errors name the key path and the value", "[unit]") {
  CHECK(error_of({{"loading", {{"final_strain", -1}}}}) == "protocol.loading.final_strain: must be in (0, 0.3], got -1");
  CHECK(error_of({{"loading", {{"final_strian", 0.02}}}}).rfind("protocol.loading.final_strian: is not a known key", 0) == 0);
  CHECK(error_of({{"walls", {{"lateral_plates", "twelve"}}}}) ==
        "protocol.walls.lateral_plates: must be an integer, got \"twelve\"");
  CHECK(error_of({{"analysis", {{"estimator", "best"}}}}).find("protocol.analysis.estimator: must be one of") == 0);
  CHECK(error_of({{"particles", {{"size_distribution", {{{"scale", 1.0}, {"mass_fraction", 0.5}}}}}}}).find(
            "mass fractions must add up to 1") != std::string::npos);
  CHECK(error_of({{"analysis", {{"estimator", "unload-reload"}}}}).find("needs loading.unload_reload.enabled") !=
        std::string::npos);
  CHECK(error_of({{"deck", {{"fragments", {{{"hook", "nowhere"}, {"text", "x"}}}}}}}).find(
            "protocol.deck.fragments[0].hook") == 0);
  CHECK(error_of({{"contact", {{"properties", {{"kn", {{"grain", 1}, {"walls", 2}}}}}}}}).find(
            "protocol.contact.properties.kn.walls: is not a known key") == 0);
  CHECK(error_of(json::array()).find("protocol: must be a JSON object") == 0);
  CHECK(error_of({{"contact", {{"normal_model", "hooke stiffness"}}}}).find("must be one word") != std::string::npos);
}

TEST_CASE("unload-reload cycles: the single-cycle keys, a list of cycles, and their errors", "[unit]") {
  // The original one-cycle keys still mean one cycle.
  const TriaxialProtocol one = TriaxialProtocol::from_json(
      {{"loading", {{"unload_reload", {{"enabled", true}, {"at_strain", 0.002}, {"amplitude", 0.0004}}}}}});
  REQUIRE(one.loading.unload_reload.schedule().size() == 1);
  CHECK(one.loading.unload_reload.schedule()[0].at_strain == 0.002);
  CHECK(one.loading.unload_reload.schedule()[0].amplitude == 0.0004);
  CHECK(TriaxialProtocol{}.loading.unload_reload.schedule().empty());
  // A list of cycles switches them on by itself, and round-trips.
  const json list = {{"loading",
                      {{"final_strain", 0.02},
                       {"unload_reload",
                        {{"cycles", {{{"at_strain", 0.002}, {"amplitude", 0.0005}}, {{"at_strain", 0.01}, {"amplitude", 0.002}}}}}}}}};
  const TriaxialProtocol many = TriaxialProtocol::from_json(list);
  const auto schedule = many.loading.unload_reload.schedule();
  REQUIRE(schedule.size() == 2);
  CHECK(schedule[1].at_strain == 0.01);
  CHECK(schedule[1].amplitude == 0.002);
  CHECK(TriaxialProtocol::from_json(many.to_json()).to_json() == many.to_json());
  // "enabled": false keeps a listed schedule off (what a packing probe does).
  json off = list;
  off["loading"]["unload_reload"]["enabled"] = false;
  CHECK(TriaxialProtocol::from_json(off).loading.unload_reload.schedule().empty());
  // Errors name the cycle.
  json bad = list;
  bad["loading"]["unload_reload"]["cycles"][1] = {{"at_strain", 0.0015}, {"amplitude", 0.001}};
  CHECK(error_of(bad).find("protocol.loading.unload_reload.cycles[1].at_strain: must be above the previous cycle's") == 0);
  bad = list;
  bad["loading"]["unload_reload"]["cycles"][0]["amplitude"] = 0.003;
  CHECK(error_of(bad) == "protocol.loading.unload_reload.cycles[0].amplitude: must be < its at_strain, got 0.003");
  bad = list;
  bad["loading"]["unload_reload"]["cycles"][1]["at_strain"] = 0.05;
  CHECK(error_of(bad) == "protocol.loading.unload_reload.cycles[1].at_strain: must be < loading.final_strain, got 0.05");
  bad = list;
  bad["loading"]["unload_reload"]["cycles"][0]["strain"] = 0.001;
  CHECK(error_of(bad).find("protocol.loading.unload_reload.cycles[0].strain: is not a known key") == 0);
  // The unload-reload estimator accepts a list of cycles.
  json est = list;
  est["analysis"]["estimator"] = "unload-reload";
  CHECK(error_of(est) == "no error");
}

TEST_CASE("loading.stop_after: shear (default) or packing", "[unit]") {
  CHECK(TriaxialProtocol{}.loading.stop_after == "shear");
  CHECK_FALSE(TriaxialProtocol{}.loading.packing_only());
  const TriaxialProtocol p = TriaxialProtocol::from_json({{"loading", {{"stop_after", "packing"}}}});
  CHECK(p.loading.packing_only());
  CHECK(TriaxialProtocol::from_json(p.to_json()).loading.packing_only());
  CHECK(error_of({{"loading", {{"stop_after", "consolidation"}}}}) ==
        "protocol.loading.stop_after: must be one of shear, packing, got 'consolidation'");
}

TEST_CASE("rate rule: one platen speed for every sample, or the sample's own strain rate", "[unit]") {
  TriaxialProtocol p;
  CHECK(p.loading.rate_rule == RateRule::PlatenSpeed);
  // The default: 1 /s at the 0.08 m reference height, whatever the sample's height.
  CHECK(p.platen_speed_m_per_s(0.05) == Approx(0.08));
  CHECK(p.platen_speed_m_per_s(0.2) == Approx(0.08));
  // I = (v / H0) d sqrt(rho / p): a taller sample is strained more slowly.
  CHECK(p.inertial_number(0.16) == Approx(0.5 * p.inertial_number(0.08)));
  CHECK(p.inertial_number() == Approx(5e-3 * std::sqrt(1200.0 / 85e3)));
  const TriaxialProtocol old = TriaxialProtocol::from_json({{"loading", {{"rate_rule", "strain-rate"}}}});
  CHECK(old.platen_speed_m_per_s(0.2) == Approx(0.2));
  CHECK(TriaxialProtocol::from_json(old.to_json()).loading.rate_rule == RateRule::StrainRate);
  CHECK(error_of({{"loading", {{"rate_rule", "inertial"}}}}) ==
        "protocol.loading.rate_rule: must be one of platen-speed, strain-rate, got 'inertial'");
  CHECK(error_of({{"loading", {{"fast_rate_factor", 0.5}}}}) == "protocol.loading.fast_rate_factor: must be in [1, 100], got 0.5");
  CHECK(error_of({{"numerics", {{"neighbor_max_per_atom", 5}}}}).find("protocol.numerics.neighbor_max_per_atom: must be in") == 0);
}
