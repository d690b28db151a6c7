#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>

#include "granevo/calibration/effect.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
using namespace granevo::calibration;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

fs::path scratch(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("granevo_cal_effects_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

const char* kRolling = R"({
  "name": "rolling_resistance",
  "description": "Resistance to rolling between grains (LIGGGHTS rolling_friction epsd2).",
  "fragment": "rolling_resistance.liggghts",
  "touches": ["contact.rolling_friction"],
  "signatures": ["peak_stress", "volumetric_strain", "small_strain_modulus"],
  "parameters": [
    {"name": "coefficient", "unit": "1", "default": 0.0, "lower": 0.0, "upper": 0.5, "scale": "lin",
     "description": "coefficientRollingFriction"}
  ]
})";

const char* kCohesion = R"({
  "name": "cohesion",
  "description": "Cohesive contacts (sjkr).",
  "fragment": "cohesion.liggghts",
  "signatures": ["peak_stress", "pressure_dependence"],
  "parameters": [
    {"name": "energy_density_J_per_m3", "unit": "J/m^3", "default": 0, "lower": 1e2, "upper": 1e6, "scale": "log"},
    {"name": "range_factor", "unit": "1", "default": 1.0, "lower": 0.5, "upper": 2.0}
  ]
})";

}  // namespace

TEST_CASE("effect descriptions load from a folder a user can add to", "[unit][calibration]") {
  const fs::path dir = scratch("good");
  io::write_text(dir / "rolling_resistance.json", kRolling);
  io::write_text(dir / "rolling_resistance.liggghts", "# fragment\n");
  const fs::path user = scratch("user");
  io::write_text(user / "cohesion.json", kCohesion);
  io::write_text(user / "cohesion.liggghts", "# fragment\n");
  const EffectLibrary lib = EffectLibrary::load({dir, user});
  CHECK(lib.names() == std::vector<std::string>{"rolling_resistance", "cohesion"});
  const auto& r = lib.get("rolling_resistance");
  CHECK(r.fragment_path() == dir / "rolling_resistance.liggghts");
  CHECK(r.touches == std::vector<std::string>{"contact.rolling_friction"});
  REQUIRE(r.parameters.size() == 1);
  CHECK(r.parameters[0].upper == 0.5);
  CHECK(r.parameter("coefficient").scale == ParameterScale::Linear);
  CHECK(lib.get("cohesion").parameters[0].scale == ParameterScale::Log);
  CHECK_THROWS_WITH(lib.get("hertz"), Catch::Contains("rolling_resistance, cohesion") && Catch::Contains("'hertz'"));
  // Written back and parsed again, a description is unchanged.
  std::vector<std::string> problems;
  const auto again = parse_effect(to_json(r), "again", problems);
  CHECK(problems.empty());
  CHECK(to_json(again) == to_json(r));
  // The same name in two folders is an error naming both files.
  io::write_text(user / "rolling_resistance.json", kRolling);
  io::write_text(user / "rolling_resistance.liggghts", "#\n");
  CHECK_THROWS_WITH(EffectLibrary::load({dir, user}), Catch::Contains("already defined in"));
  fs::remove_all(dir);
  fs::remove_all(user);
}

TEST_CASE("a broken effect description lists every problem with its key", "[unit][calibration]") {
  const fs::path dir = scratch("broken");
  io::write_text(dir / "friction.json", R"({
    "name": "friction_coefficient",
    "description": "",
    "fragment": "../friction.liggghts",
    "touches": ["contact friction"],
    "signatures": ["peak_stress", "smell"],
    "colour": "red",
    "parameters": [
      {"name": "mu", "unit": "1", "default": 0.9, "lower": 0.0, "upper": 0.8},
      {"name": "mu", "unit": "", "default": 1, "lower": 0, "upper": 2, "scale": "log"},
      {"name": "Bad-Name", "unit": "1", "default": 1, "lower": 2, "upper": 1, "scale": "cubic", "step": 0.1},
      {"name": "k", "unit": "N/m", "lower": 1}
    ]
  })");
  try {
    (void)EffectLibrary::load({dir});
    FAIL("no error");
  } catch (const EffectError& e) {
    const auto& p = e.problems();
    INFO([&] { std::string s; for (const auto& x : p) s += x + "\n"; return s; }());
    auto has = [&](const std::string& key, const std::string& words) {
      return std::any_of(p.begin(), p.end(), [&](const std::string& s) {
        return s.find(": " + key + ": ") != std::string::npos && s.find(words) != std::string::npos;
      });
    };
    CHECK(has("colour", "unknown key"));
    CHECK(has("description", "must not be empty"));
    CHECK(has("fragment", "must be a file name"));
    CHECK(has("touches[0]", "dotted protocol key"));
    CHECK(has("signatures[1]", "must be one of"));
    CHECK(has("parameters[0].default", "must lie in [lower, upper]"));
    CHECK(has("parameters[1].name", "duplicate"));
    CHECK(has("parameters[1].unit", "must not be empty"));
    CHECK(has("parameters[1].lower", "must be > 0 on a log scale"));
    CHECK(has("parameters[2].name", "starting with a lower-case letter"));
    CHECK(has("parameters[2].scale", "\"lin\" or \"log\""));
    CHECK(has("parameters[2].step", "unknown key"));
    CHECK(has("parameters[2].upper", "must be > lower"));
    CHECK(has("parameters[3].default", "missing"));
    CHECK(has("parameters[3].upper", "missing"));
    CHECK(has("name", "must equal the file name 'friction'"));
    CHECK(p.size() == 16);
  }
  fs::remove_all(dir);
}

TEST_CASE("the parameter space maps [0, 1] to user units, linearly or logarithmically", "[unit][calibration]") {
  std::vector<std::string> problems;
  const auto rolling = parse_effect(json::parse(kRolling), "r", problems);
  const auto cohesion = parse_effect(json::parse(kCohesion), "c", problems);
  REQUIRE(problems.empty());
  const ParameterSpace space({rolling, cohesion});
  CHECK(space.dimension() == 3);
  CHECK(space.names() == std::vector<std::string>{"rolling_resistance.coefficient", "cohesion.energy_density_J_per_m3",
                                                  "cohesion.range_factor"});
  const auto v = space.from_normalised({0.5, 0.5, 1.0});
  CHECK(v[0] == Approx(0.25));
  CHECK(v[1] == Approx(1e4));  // sqrt(1e2 1e6)
  CHECK(v[2] == Approx(2.0));
  CHECK(space.from_normalised({0.0, 0.0, 0.0})[1] == Approx(1e2));
  CHECK(space.from_normalised({0.25, 0.25, 0.0})[1] == Approx(1e3));
  for (double x : {0.0, 0.1, 0.37, 0.9, 1.0}) {
    const auto back = space.to_normalised(space.from_normalised({x, x, x}));
    for (double b : back) CHECK(b == Approx(x).margin(1e-12));
  }
  // Out of [0, 1]: clamped, so the value reported is the one simulated.
  CHECK(space.from_normalised({-0.3, 1.7, 0.5})[0] == 0.0);
  CHECK(space.from_normalised({-0.3, 1.7, 0.5})[1] == Approx(1e6));
  // The "off" default 0 of a log parameter starts the search at its lower bound.
  CHECK(space.defaults() == std::vector<double>{0.0, 0.0, 1.0});
  const auto x0 = space.initial_normalised();
  CHECK(x0[0] == 0.0);
  CHECK(x0[1] == 0.0);
  CHECK(x0[2] == Approx(1.0 / 3.0));  // lin: (1 - 0.5) / (2 - 0.5)
  const auto settings = space.settings({0.1, 5e3, 1.5});
  REQUIRE(settings.size() == 2);
  CHECK(settings[1].effect == "cohesion");
  CHECK(settings[1].parameters.at("energy_density_J_per_m3") == 5e3);
  CHECK(space.values_json({0.1, 5e3, 1.5})["rolling_resistance"]["coefficient"] == 0.1);
  CHECK(space.values_from(settings) == std::vector<double>{0.1, 5e3, 1.5});
  // A fit that ends at an end of a range is named (lower and upper; an interior value is not).
  CHECK(space.at_range_edge({0.1, 5e3, 1.5}).empty());
  CHECK(space.at_range_edge(space.from_normalised({0.0, 0.5, 1.0})) ==
        std::vector<std::string>{"rolling_resistance.coefficient = 0 (its lower bound)",
                                 "cohesion.range_factor = 2 (its upper bound)"});
  CHECK_THROWS_AS(space.from_normalised({0.5}), InputError);
  CHECK_THROWS_AS(space.from_normalised({0.5, NAN, 0.5}), InputError);
  CHECK_THROWS_AS(ParameterSpace({rolling, rolling}), InputError);
}

TEST_CASE("models: JSON round trip, defaults filled, bad values named", "[unit][calibration]") {
  std::vector<std::string> problems;
  const EffectLibrary lib({parse_effect(json::parse(kRolling), "r", problems), parse_effect(json::parse(kCohesion), "c", problems)});
  const json j = json::parse(R"({"protocol": {"confining_pressure_Pa": 85000},
                                  "effects": [{"name": "cohesion", "parameters": {"energy_density_J_per_m3": 2000}}]})");
  const ModelSpec m = model_from_json(j);
  CHECK(model_from_json(to_json(m)).effects == m.effects);
  CHECK(m.protocol["confining_pressure_Pa"] == 85000);
  const ModelSpec full = complete_model(m, lib);
  CHECK(full.effects[0].parameters.at("range_factor") == 1.0);
  const ModelSpec more = full.with({"rolling_resistance", {{"coefficient", 0.1}}}).with({"cohesion", {{"energy_density_J_per_m3", 3000}}});
  REQUIRE(more.effects.size() == 2);
  CHECK(more.find("cohesion")->parameters.at("energy_density_J_per_m3") == 3000);
  CHECK_THROWS_WITH(complete_model(model_from_json(json::parse(R"({"effects": [{"name": "hertz"}]})")), lib),
                    Catch::Contains("model.effects[0].name"));
  CHECK_THROWS_WITH(complete_model(model_from_json(json::parse(
                                       R"({"effects": [{"name": "rolling_resistance", "parameters": {"coefficient": 0.9}}]})")),
                                   lib),
                    Catch::Contains("model.effects[0].parameters.coefficient") && Catch::Contains("0.9"));
  CHECK_THROWS_WITH(complete_model(model_from_json(json::parse(
                                       R"({"effects": [{"name": "rolling_resistance", "parameters": {"mu": 0.1}}]})")),
                                   lib),
                    Catch::Contains("not a parameter of rolling_resistance"));
  CHECK_THROWS_WITH(model_from_json(json::parse(R"({"effect": []})")), Catch::Contains("model.effect"));
  CHECK_THROWS_WITH(model_from_json(json::parse(R"({"effects": [{"name": "a"}, {"name": "a"}]})")),
                    Catch::Contains("given twice"));
  CHECK_THROWS_WITH(model_from_json(json::parse(R"({"effects": [{"name": "a", "parameters": {"p": "x"}}]})")),
                    Catch::Contains("model.effects[0].parameters.p"));
}

namespace {

const char* kCapillary = R"({
  "name": "wet",
  "description": "Liquid bridges.",
  "fragment": "wet.liggghts",
  "parameters": [
    {"name": "surface_tension_N_per_m", "unit": "N/m", "default": 0, "lower": 0.01, "upper": 0.5, "scale": "log", "limits": [0, null]}
  ],
  "constants": [
    {"name": "liquid_content", "unit": "1", "default": 0.01, "lower": 1e-4, "upper": 0.1, "limits": [0, 1]},
    {"name": "contact_angle_deg", "unit": "deg", "default": 0, "lower": 0, "upper": 80, "limits": [0, 180]}
  ]
})";

}  // namespace

TEST_CASE("constants: physical settings a model states and a calibration never fits", "[unit][calibration]") {
  std::vector<std::string> problems;
  const EffectDescription wet = parse_effect(json::parse(kCapillary), "wet.json", problems);
  REQUIRE(problems.empty());
  REQUIRE(wet.constants.size() == 2);
  CHECK(wet.find_setting("liquid_content") == &wet.constants[0]);
  CHECK(wet.find_setting("surface_tension_N_per_m") == &wet.parameters[0]);
  CHECK(wet.find_setting("nothing") == nullptr);
  CHECK(wet.constants[1].limit_max == 180.0);
  CHECK_FALSE(wet.parameters[0].limit_max.has_value());
  // Round trip keeps constants and limits.
  const EffectDescription again = parse_effect(to_json(wet), "again", problems);
  CHECK(problems.empty());
  CHECK(to_json(again) == to_json(wet));
  CHECK(to_json(wet)["constants"][0]["limits"] == json::parse("[0, 1]"));
  CHECK(to_json(wet)["parameters"][0]["limits"] == json::parse("[0, null]"));
  // The search space holds the fitted parameter only: one dimension, one charge.
  const ParameterSpace space({wet});
  CHECK(space.dimension() == 1);
  CHECK(space.names() == std::vector<std::string>{"wet.surface_tension_N_per_m"});
  // A model sets a constant like a parameter; missing ones take their default; bounds checked.
  const EffectLibrary lib({wet});
  const ModelSpec m = complete_model(
      model_from_json(json::parse(R"({"effects": [{"name": "wet", "parameters": {"surface_tension_N_per_m": 0.07, "contact_angle_deg": 30}}]})")),
      lib);
  CHECK(m.effects[0].parameters.at("liquid_content") == 0.01);
  CHECK(m.effects[0].parameters.at("contact_angle_deg") == 30.0);
  CHECK_THROWS_WITH(complete_model(model_from_json(json::parse(
                                       R"({"effects": [{"name": "wet", "parameters": {"contact_angle_deg": 120}}]})")),
                                   lib),
                    Catch::Contains("model.effects[0].parameters.contact_angle_deg") && Catch::Contains("[0, 80] deg") &&
                        Catch::Contains("120"));
  CHECK_THROWS_WITH(complete_model(model_from_json(json::parse(R"({"effects": [{"name": "wet", "parameters": {"volume": 1}}]})")), lib),
                    Catch::Contains("liquid_content (constant)"));
  // A calibration step replaces the fitted values and keeps the user's constants.
  const ModelSpec stepped = m.with(space.settings({0.2}).front());
  CHECK(stepped.effects[0].parameters.at("surface_tension_N_per_m") == 0.2);
  CHECK(stepped.effects[0].parameters.at("contact_angle_deg") == 30.0);
}

TEST_CASE("limits, bounds and defaults are checked before any run, naming file, line and key", "[unit][calibration]") {
  const fs::path dir = scratch("limits");
  // Line numbers: 1 "{", 2 name, ...; the parameter objects start on lines 6 and 8.
  io::write_text(dir / "wide.json", R"({
  "name": "wide",
  "description": "A user's copy of an effect with its bounds widened past what is physical.",
  "fragment": "wide.liggghts",
  "parameters": [
    {"name": "angle_deg", "unit": "deg", "default": 0, "lower": 0, "upper": 200,
     "limits": [0, 180]},
    {"name": "mu", "unit": "1", "default": -0.1, "lower": -0.5, "upper": 1, "limits": [0, null]},
    {"name": "k", "unit": "1", "default": 1, "lower": 0.5, "upper": 2, "limits": [3, 1]}
  ],
  "constants": [
    {"name": "angle_deg", "unit": "1", "default": 0.5, "lower": 0, "upper": 1},
    {"name": "c", "unit": "1", "default": 5, "lower": 0, "upper": 1, "scale": "log"}
  ]
})");
  io::write_text(dir / "wide.liggghts", "#\n");
  try {
    (void)EffectLibrary::load({dir});
    FAIL("no error");
  } catch (const EffectError& e) {
    const auto& p = e.problems();
    INFO([&] { std::string s; for (const auto& x : p) s += x + "\n"; return s; }());
    auto has = [&](const std::string& text) {
      return std::any_of(p.begin(), p.end(), [&](const std::string& s) { return s.find(text) != std::string::npos; });
    };
    const std::string f = (dir / "wide.json").string();
    CHECK(has(f + ":6: parameters[0].upper: lies outside the limits [0, 180] deg"));
    CHECK(has(f + ":8: parameters[1].lower: lies outside the limits [0, inf]"));
    CHECK(has(f + ":8: parameters[1].default: lies outside the limits"));
    CHECK(has(f + ":9: parameters[2].limits: max must be > min"));
    CHECK(has(f + ":12: constants[0].name: duplicate name"));
    CHECK(has(f + ":13: constants[1].default: must lie in [lower, upper] = [0, 1], got 5"));
    CHECK(has(f + ":13: constants[1].scale: unknown key"));
  }
  fs::remove_all(dir);
}

TEST_CASE("JSON key lines: every key and array element with its line", "[unit][calibration]") {
  const JsonLines lines = json_key_lines("{\n  \"a\": 1,\n  \"b\": [\n    {\"c\": \"x}\\\"\",\n     \"d\": [1,\n 2]}\n  ]\n}\n");
  CHECK(lines.at("a") == 2);
  CHECK(lines.at("b") == 3);
  CHECK(lines.at("b[0]") == 4);
  CHECK(lines.at("b[0].c") == 4);
  CHECK(lines.at("b[0].d") == 5);
  CHECK(lines.at("b[0].d[1]") == 6);
  CHECK(json_key_lines("[1, 2").size() == 2);  // unfinished: what was read
}
