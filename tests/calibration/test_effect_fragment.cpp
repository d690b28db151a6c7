// Expressions, effect fragments (#@set, #@let, #@hook) and their application to a protocol.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>

#include "granevo/calibration/effect_fragment.hpp"
#include "granevo/calibration/expression.hpp"
#include "granevo/error.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
using namespace granevo::calibration;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

bool has_problem(const std::vector<std::string>& problems, const std::string& text) {
  for (const auto& p : problems)
    if (p.find(text) != std::string::npos) return true;
  return false;
}

EffectDescription described(const std::string& name, std::vector<std::string> touches, std::vector<EffectParameter> params) {
  EffectDescription e;
  e.name = name;
  e.description = "test";
  e.fragment = name + ".liggghts";
  e.touches = std::move(touches);
  e.parameters = std::move(params);
  return e;
}

}  // namespace

TEST_CASE("expressions: precedence, power, functions and dotted names", "[unit][calibration]") {
  const Variables v{{"spread", 0.2}, {"contact.friction", 0.25}, {"x", 3.0}};
  CHECK(evaluate_expression("1 - spread", v, "t") == Approx(0.8));
  CHECK(evaluate_expression("2 + 3 * 4 ^ 2", v, "t") == Approx(50));
  CHECK(evaluate_expression("2 ^ 3 ^ 2", v, "t") == Approx(512));  // right-associative
  CHECK(evaluate_expression("-2 ^ 2", v, "t") == Approx(-4));
  CHECK(evaluate_expression("(1 + x) / 2", v, "t") == Approx(2));
  CHECK(evaluate_expression("round(200 * 2.537)", v, "t") == 507.0);
  CHECK(evaluate_expression("floor(2.7) + ceil(2.2)", v, "t") == 5.0);
  CHECK(evaluate_expression("sqrt(16) + cbrt(27) + pow(2, 10) + max(1, 5, 3) + min(4, -1) + abs(-2)", v, "t") ==
        Approx(4 + 3 + 1024 + 5 - 1 + 2));
  CHECK(evaluate_expression("exp(log(7))", v, "t") == Approx(7));
  CHECK(evaluate_expression("2 * contact.friction", v, "t") == Approx(0.5));
  CHECK(evaluate_expression("1e-3 * 2.5E2", v, "t") == Approx(0.25));
  CHECK(evaluate_expression("pi", v, "t") == Approx(M_PI));
  CHECK(expression_names("a.b * c + sqrt(d)", "t") == std::vector<std::string>{"a.b", "c", "d"});
}

TEST_CASE("expressions: every error names where, the expression and the problem", "[unit][calibration]") {
  const Variables v{{"x", 1.0}};
  auto message = [&](const std::string& text) {
    try {
      (void)evaluate_expression(text, v, "effect e (f.liggghts:3)");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  CHECK_THAT(message("y + 1"), Catch::Contains("f.liggghts:3") && Catch::Contains("unknown name 'y'"));
  CHECK_THAT(message("1 +"), Catch::Contains("ends too early"));
  CHECK_THAT(message("(1 + 2"), Catch::Contains("missing ')'"));
  CHECK_THAT(message("foo(1)"), Catch::Contains("unknown function 'foo'"));
  CHECK_THAT(message("1 / 0"), Catch::Contains("not a finite number"));
  CHECK_THAT(message("sqrt(1, 2)"), Catch::Contains("sqrt takes 1 argument"));
  CHECK_THAT(message("2 $ 3"), Catch::Contains("unexpected '$'"));
}

TEST_CASE("fragments: directives, hooks and every problem with its line", "[unit][calibration]") {
  std::vector<std::string> problems;
  const std::string text =
      "# comment\n"
      "#@let half = coefficient / 2\n"
      "#@set contact.friction = {{half * 2}}\n"
      "#@hook before_shear\n"
      "fix drag all viscous {{coefficient * 10}}\n"
      "#@hook finish\n"
      "# a comment inside a hook is kept\n";
  const EffectFragment f = parse_fragment(text, "good.liggghts", problems);
  CHECK(problems.empty());
  REQUIRE(f.settings.size() == 2);
  CHECK(f.settings[0].let);
  CHECK(f.settings[0].key == "half");
  CHECK(f.settings[1].key == "contact.friction");
  CHECK(f.settings[1].line == 3);
  REQUIRE(f.hooks.size() == 2);
  CHECK(f.hooks[0].hook == "before_shear");
  CHECK(f.hooks[0].first_line == 5);

  problems.clear();
  const std::string bad =
      "fix early all viscous 1\n"
      "#@sett contact.friction = 1\n"
      "#@set contact.friction\n"
      "#@set bad key = 1\n"
      "#@let 1x = 2\n"
      "#@hook middle\n"
      "#@hook setup\n"
      "fix x all viscous {{1 +}}\n"
      "fix y all viscous {{coefficient\n"
      "#@frob\n";
  (void)parse_fragment(bad, "bad.liggghts", problems);
  CHECK(has_problem(problems, "bad.liggghts:1: deck text before the first '#@hook NAME' line"));
  CHECK(has_problem(problems, "bad.liggghts:2: unknown directive '#@sett'"));
  CHECK(has_problem(problems, "bad.liggghts:3: #@set needs 'KEY = VALUE'"));
  CHECK(has_problem(problems, "bad.liggghts:4: #@set: 'bad key' is not a dotted protocol key"));
  CHECK(has_problem(problems, "bad.liggghts:5: #@let: '1x' is not a name"));
  CHECK(has_problem(problems, "bad.liggghts:6: #@hook: unknown hook 'middle'"));
  CHECK(has_problem(problems, "bad.liggghts:8:"));
  CHECK(has_problem(problems, "bad.liggghts:9: '{{' without a closing '}}'"));
  CHECK(has_problem(problems, "bad.liggghts:10: unknown directive '#@frob'"));
}

TEST_CASE("fragments agree with their description: touches and parameter names", "[unit][calibration]") {
  std::vector<std::string> problems;
  const EffectFragment f = parse_fragment(
      "#@let k = scale * derived.normal_stiffness_N_per_m\n"
      "#@set contact.friction = {{scale}}\n"
      "#@set walls.platen_friction = {{k + typo}}\n"
      "#@hook setup\n"
      "fix g all gravity {{gee}} vector 0 0 -1\n",
      "f.liggghts", problems);
  REQUIRE(problems.empty());
  const EffectDescription e = described("f", {"contact.friction"}, {{"scale", "1", "", 0.0, 0.0, 1.0, ParameterScale::Linear, ""}});
  check_fragment(e, f, problems);
  CHECK(has_problem(problems, "f.liggghts:3: #@set walls.platen_friction: the key must be listed in the description's \"touches\""));
  CHECK(has_problem(problems, "f.liggghts:3: 'k + typo': 'typo' is not a parameter of f"));
  CHECK(has_problem(problems, "f.liggghts:5: 'gee': 'gee' is not a parameter of f"));
  CHECK_FALSE(has_problem(problems, "'k'"));  // a #@let name is known below it
  CHECK(problems.size() == 3);
}

TEST_CASE("applying a fragment sets protocol keys and appends hook text", "[unit][calibration]") {
  std::vector<std::string> problems;
  const EffectFragment f = parse_fragment(
      "#@let double_mu = 2 * coefficient\n"
      "#@set contact.friction = {{double_mu}}\n"
      "#@set contact.properties.coefficientRollingFriction = {\"grain\": {{contact.friction / 10}}, \"lateral_wall\": 0, \"platen\": 0}\n"
      "#@set contact.rolling_model = \"epsd2\"\n"
      "#@set numerics.timestep_fraction = {{numerics.timestep_fraction * (1 - coefficient)^1.5}}\n"
      "#@hook before_shear\n"
      "fix drag all viscous {{derived.sphere_mass_kg * 100}}\n",
      "r.liggghts", problems);
  REQUIRE(problems.empty());
  const json protocol = {{"contact", {{"friction", 0.25}, {"properties", json::object()}, {"rolling_model", ""}}},
                         {"numerics", {{"timestep_fraction", 0.18}}},
                         {"deck", {{"fragments", json::array()}}}};
  const json out = apply_fragment(f, protocol, {{"coefficient", 0.2}, {"derived.sphere_mass_kg", 7.854e-5}}, "effect r");
  CHECK(out["contact"]["friction"].get<double>() == Approx(0.4));
  // A #@set sees the values set above it.
  CHECK(out["contact"]["properties"]["coefficientRollingFriction"]["grain"].get<double>() == Approx(0.04));
  CHECK(out["contact"]["rolling_model"] == "epsd2");
  CHECK(out["numerics"]["timestep_fraction"].get<double>() == Approx(0.18 * std::pow(0.8, 1.5)));
  REQUIRE(out["deck"]["fragments"].size() == 1);
  CHECK(out["deck"]["fragments"][0]["hook"] == "before_shear");
  CHECK_THAT(out["deck"]["fragments"][0]["text"].get<std::string>(), Catch::Contains("fix drag all viscous 0.00785"));
  CHECK(protocol["contact"]["friction"].get<double>() == 0.25);  // the input is not changed

  // A path through a non-object, and a value that is not JSON after substitution.
  const EffectFragment bad = parse_fragment("#@set contact.friction.grain = 1\n", "b.liggghts", problems);
  CHECK_THROWS_WITH(apply_fragment(bad, protocol, {}, "effect b"), Catch::Contains("'contact.friction' is not an object"));
  const EffectFragment notjson = parse_fragment("#@set contact.rolling_model = epsd2\n", "n.liggghts", problems);
  CHECK_THROWS_WITH(apply_fragment(notjson, protocol, {}, "effect n"),
                    Catch::Contains("n.liggghts:1") && Catch::Contains("not JSON after substitution: 'epsd2'"));
}

TEST_CASE("numeric leaves, dotted lookup and the off test", "[unit][calibration]") {
  const json j = {{"a", {{"b", 1.5}, {"c", "text"}, {"d", {{"e", 2}}}}}, {"f", json::array({1, 2})}, {"g", nullptr}};
  const Variables v = numeric_leaves(j);
  CHECK(v.size() == 2);
  CHECK(v.at("a.b") == 1.5);
  CHECK(v.at("a.d.e") == 2.0);
  REQUIRE(find_dotted(j, "a.d.e"));
  CHECK(find_dotted(j, "a.d.e")->get<int>() == 2);
  CHECK(find_dotted(j, "a.x") == nullptr);
  CHECK(find_dotted(j, "a.b.c") == nullptr);

  const EffectDescription e = described("e", {}, {{"mu", "1", "", 0.25, 0.05, 1.0, ParameterScale::Linear, ""}});
  CHECK(effect_is_off(e, {"e", {{"mu", 0.25}}}));
  CHECK(effect_is_off(e, {"e", {{"mu", 0.25 + 1e-12}}}));  // a round trip through [0, 1]
  CHECK_FALSE(effect_is_off(e, {"e", {{"mu", 0.26}}}));
  CHECK_FALSE(effect_is_off(described("switch", {}, {}), {"switch", {}}));  // a switch is on when named
}

TEST_CASE("defaults bound to the model's protocol", "[unit][calibration]") {
  EffectParameter p{"coefficient", "1", "", 0.25, 0.05, 1.0, ParameterScale::Linear, ""};
  p.default_from = "contact.friction";
  const EffectDescription e = described("friction", {"contact.friction"}, {p});
  const EffectDescription bound = bind_protocol_defaults(e, {{"contact", {{"friction", 0.4}}}});
  CHECK(bound.parameters[0].default_value == 0.4);
  CHECK_THROWS_WITH(bind_protocol_defaults(e, {{"contact", {{"friction", 1.5}}}}),
                    Catch::Contains("default_from contact.friction") && Catch::Contains("bounds [0.05, 1]") &&
                        Catch::Contains("got 1.5"));
  CHECK_THROWS_WITH(bind_protocol_defaults(e, {{"contact", json::object()}}), Catch::Contains("must name a number in the protocol"));
}

TEST_CASE("an effect folder whose fragment disagrees with its description lists every problem", "[unit][calibration]") {
  const fs::path dir = fs::temp_directory_path() / "granevo_test_fragment_folder";
  fs::remove_all(dir);
  fs::create_directories(dir);
  io::write_text(dir / "wobbly.json", R"({"name": "wobbly", "description": "d", "fragment": "wobbly.liggghts",
    "touches": ["contact.friction"], "parameters": [{"name": "amount", "unit": "1", "default": 0, "lower": 0, "upper": 1,
    "default_from": "not a key"}]})");
  io::write_text(dir / "wobbly.liggghts", "#@set walls.platen_friction = {{amuont}}\n#@hook nowhere\n");
  try {
    (void)EffectLibrary::load({dir});
    FAIL("no error");
  } catch (const EffectError& e) {
    CHECK(has_problem(e.problems(), "default_from: must be a dotted protocol key"));
    CHECK(has_problem(e.problems(), "wobbly.liggghts:1: #@set walls.platen_friction: the key must be listed"));
    CHECK(has_problem(e.problems(), "wobbly.liggghts:1: 'amuont': 'amuont' is not a parameter of wobbly"));
    CHECK(has_problem(e.problems(), "wobbly.liggghts:2: #@hook: unknown hook 'nowhere'"));
  }
  fs::remove_all(dir);
}

TEST_CASE("expressions: trigonometry and value_or for a key an earlier effect may have set", "[unit][calibration]") {
  const Variables v{{"contact.properties.UnloadingStiffness", 3.0}, {"theta", M_PI / 3}};
  CHECK(evaluate_expression("cos(theta) + sin(0) + tan(0)", v, "t") == Approx(0.5));
  CHECK(evaluate_expression("value_or(contact.properties.UnloadingStiffness, 1)", v, "t") == 3.0);
  CHECK(evaluate_expression("2 * value_or(contact.properties.pullOffForce.grain, -0.5)", v, "t") == -1.0);
  // The optional name is not a name the expression needs (a fragment check does not ask for it).
  CHECK(expression_names("value_or(a.b, c) + d", "t") == std::vector<std::string>{"c", "d"});
  CHECK_THROWS_WITH(evaluate_expression("value_or(1, 2)", v, "t"), Catch::Contains("value_or takes a name first"));
  CHECK_THROWS_WITH(evaluate_expression("value_or(a)", v, "t"), Catch::Contains("value_or takes two arguments"));
}
