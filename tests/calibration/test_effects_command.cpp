// The effect library's checks against the installed LIGGGHTS build (its style table from
// `liggghts -h`) and `granevo effects` (unit: no simulation; the table is read once, ~0.1 s).
#include <catch2/catch.hpp>

#include "scratch.hpp"
#include <filesystem>

#include "cli.hpp"
#include "granevo/calibration/effect_fragment.hpp"
#include "granevo/calibration/effect_styles.hpp"
#include "granevo/calibration/liggghts_simulator.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
using namespace granevo::calibration;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

fs::path scratch(const std::string& name) { return testing::scratch_dir("granevo_effects_cmd_", name); }

const char* kHelp = R"(LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0, compiled 2022-01-26)

Command line options:

-echo none/screen/log/both  : echoing of input script (-e)

Style options compiled with this executable

* Pair styles:

gran                            bubble

* Normal models for pair gran:

edinburgh/stiffness             hertz                           hooke/stiffness

* Tangential models for pair gran:

history                         tan_luding

* Cohesion models for pair gran:

sjkr                            washino/capillary/viscous

* Rolling models for pair gran:

cdt                             epsd2

* Fix styles

adapt                           particledistribution/discrete/numberbased
wall/gran
)";

void user_effect(const fs::path& dir, const std::string& name, const std::string& fragment) {
  io::write_text(dir / (name + ".json"), R"({"name": ")" + name + R"(", "description": "A user effect.", "fragment": ")" +
                                             name + R"(.liggghts", "touches": ["contact.normal_model"],
  "parameters": [{"name": "x", "unit": "1", "default": 0, "lower": 0, "upper": 1}]})");
  io::write_text(dir / (name + ".liggghts"), fragment);
}

}  // namespace

TEST_CASE("the style table of `liggghts -h` by family", "[unit][calibration]") {
  const LiggghtsStyles s = parse_liggghts_help(kHelp, "test");
  CHECK(s.available);
  CHECK(s.version == "LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0, compiled 2022-01-26)");
  CHECK(s.has("normal", "edinburgh/stiffness"));
  CHECK(s.has("cohesion", "washino/capillary/viscous"));
  CHECK(s.has("rolling", "epsd2"));
  CHECK(s.has("fix", "particledistribution/discrete/numberbased"));
  CHECK(s.has("pair", "gran"));
  CHECK_FALSE(s.has("normal", "sjkr"));  // a cohesion model, not a normal one
  CHECK_FALSE(s.has("cohesion", "-echo"));
  CHECK(s.list("tangential") == "history, tan_luding");
  CHECK_FALSE(parse_liggghts_help("liggghts: command not found", "x").available);
}

TEST_CASE("a fragment naming a model the build lacks is a problem with its file, line and key", "[unit][calibration]") {
  const LiggghtsStyles s = parse_liggghts_help(kHelp, "test");
  std::vector<std::string> problems;
  const EffectFragment f = parse_fragment(
      "# models\n"
      "#@set contact.normal_model = \"foo/bar\"\n"
      "#@set contact.cohesion_model = \"sjkr\"\n"
      "#@set contact.rolling_model = \"{{name}}\"\n"
      "#@set contact.tangential_model = \"history\"\n"
      "#@hook setup\n"
      "pair_style gran model hooke/stiffness tangential history cohesion nope rolling_friction cdt\n"
      "fix w all wall/gran model hertz tangential no_history mesh n_meshes 1 meshes top\n",
      "f.liggghts", problems);
  REQUIRE(problems.empty());
  const auto models = fragment_models(f);
  CHECK(models.size() == 10);  // 3 literal #@set (the placeholder is left out), pair gran + 4, wall/gran's 2
  check_fragment_styles(f, s, problems);
  INFO([&] { std::string t; for (const auto& x : problems) t += x + "\n"; return t; }());
  REQUIRE(problems.size() == 3);
  CHECK_THAT(problems[0], Catch::StartsWith("f.liggghts:2: #@set contact.normal_model: LIGGGHTS normal model 'foo/bar' is "
                                            "not in this build") &&
                              Catch::Contains("edinburgh/stiffness, hertz, hooke/stiffness"));
  CHECK_THAT(problems[1], Catch::StartsWith("f.liggghts:7: pair_style ... cohesion: LIGGGHTS cohesion model 'nope'"));
  CHECK_THAT(problems[2], Catch::StartsWith("f.liggghts:8: fix ... tangential: LIGGGHTS tangential model 'no_history'"));
  // Without a table nothing is refused (the run would report LIGGGHTS' own error).
  std::vector<std::string> none;
  check_fragment_styles(f, LiggghtsStyles{}, none);
  CHECK(none.empty());
}

TEST_CASE("the installed LIGGGHTS has every model the built-in effects and the stock deck use", "[unit][calibration]") {
  const LiggghtsStyles& s = installed_liggghts_styles();
  INFO(s.source);
  REQUIRE(s.available);  // scripts/setup installs the liggghts package beside libliggghts
  CHECK_THAT(s.version, Catch::Contains("3.8"));
  CHECK(s.has("normal", "hooke/stiffness"));
  CHECK(s.has("tangential", "history"));
  int named = 0;
  const EffectLibrary library = load_effect_library();
  for (const auto& e : library.effects())
    for (const auto& m : fragment_models(load_fragment(e))) {
      INFO(e.name << ": " << m.category << " " << m.name);
      CHECK(s.has(m.category, m.name));
      ++named;
    }
  CHECK(named >= 8);  // hertz, cohesion, rolling, capillary, adhesion and elastic_plastic (2 each)
}

TEST_CASE("loading the library refuses an unknown model or hook before any run", "[unit][calibration]") {
  const fs::path dir = scratch("bad_models");
  user_effect(dir, "foo", "# a model this build lacks\n#@set contact.normal_model = \"foo/bar\"\n");
  user_effect(dir, "hooked", "#@hook after_shear\nfix x all gravity 9.81 vector 0 0 -1\n");
  user_effect(dir, "pair", "#@hook setup\npair_style gran model foo/bar tangential history\n");
  try {
    (void)load_effect_library({dir});
    FAIL("no error");
  } catch (const EffectError& e) {
    const auto& p = e.problems();
    INFO([&] { std::string t; for (const auto& x : p) t += x + "\n"; return t; }());
    REQUIRE(p.size() == 3);
    CHECK_THAT(p[0], Catch::StartsWith((dir / "foo.liggghts").string() +
                                       ":2: #@set contact.normal_model: LIGGGHTS normal model 'foo/bar' is not in this build"));
    CHECK_THAT(p[1], Catch::StartsWith((dir / "hooked.liggghts").string() + ":1: #@hook: unknown hook 'after_shear'"));
    CHECK_THAT(p[2], Catch::StartsWith((dir / "pair.liggghts").string() + ":2: pair_style ... model: LIGGGHTS normal model 'foo/bar'"));
  }
  // The commands that load the library refuse it the same way, before any run.
  auto r = testing::run_cli({"effects", "--effects", dir.string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("foo.liggghts:2: #@set contact.normal_model") && Catch::Contains("3 problems"));
  r = testing::run_cli({"compare", std::string(GRANEVO_SOURCE_DIR) + "/tests/data/datasets/good", "--out",
                        (dir / "out").string(), "--effects", dir.string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("'foo/bar' is not in this build"));
  CHECK_FALSE(fs::exists(dir / "out" / "runs"));
  fs::remove_all(dir);
}

TEST_CASE("granevo effects lists the library with units, bounds, signatures, hooks and sources", "[unit][calibration]") {
  const std::string user = std::string(GRANEVO_SOURCE_DIR) + "/tests/data/effects_user";
  auto r = testing::run_cli({"effects", "--json", "--effects", user});
  REQUIRE(r.exit_code == 0);
  const json j = json::parse(r.out);
  CHECK(j["builtin"].get<int>() >= 13);
  CHECK(j["user"] == 1);
  CHECK(j["liggghts_styles"]["checked"] == true);
  std::map<std::string, json> by_name;
  for (const auto& e : j["effects"]) by_name[e["name"].get<std::string>()] = e;
  for (const char* name : {"capillary", "adhesion", "elastic_plastic", "cohesion", "friction", "hertz", "gravity"})
    CHECK(by_name.count(name) == 1);
  const json& cap = by_name.at("capillary");
  CHECK(cap["builtin"] == true);
  CHECK_THAT(cap["source"].get<std::string>(), Catch::EndsWith("capillary.json"));
  CHECK(cap["parameters"][0]["unit"] == "N/m");
  CHECK(cap["parameters"][0]["off"] == 0.0);
  CHECK(cap["parameters"][0]["scale"] == "log");
  CHECK(cap["constants"].size() == 2);
  CHECK(cap["liggghts_models"][0]["name"] == "washino/capillary/viscous");
  CHECK(cap["hooks"] == json::parse(R"(["after_packing"])"));  // packed dry, wetted before the consolidation
  CHECK(by_name.at("friction")["parameters"][0]["off"] == 0.25);  // the stock protocol's value (default_from)
  CHECK(by_name.at("friction")["parameters"][0]["default_from"] == "contact.friction");
  CHECK(by_name.at("gravity")["builtin"] == false);
  CHECK(by_name.at("gravity")["hooks"] == json::parse(R"(["after_packing"])"));
  CHECK_FALSE(by_name.at("adhesion")["summary"].get<std::string>().empty());
  CHECK(by_name.at("adhesion")["summary"].get<std::string>().size() < by_name.at("adhesion")["description"].get<std::string>().size());
  // The text listing names each effect with its parameter line.
  r = testing::run_cli({"effects"});
  REQUIRE(r.exit_code == 0);
  CHECK_THAT(r.out, Catch::Contains("capillary  [built-in]") &&
                        Catch::Contains("parameter surface_tension_N_per_m [N/m]: off 0; bounds 0.01 to 0.5, log scale") &&
                        Catch::Contains("constant contact_angle_deg [deg]: 0 unless the model sets it") &&
                        Catch::Contains("LIGGGHTS models: cohesion washino/capillary/viscous"));
}

TEST_CASE("granevo effects --protocol-for prints the protocol a model runs, effects applied", "[unit][calibration]") {
  const fs::path dir = scratch("protocol_for");
  io::write_text(dir / "model.json",
                 R"({"protocol": {"packing": {"growth_steps": 1500}}, "effects": [{"name": "elastic_plastic", "parameters": {"unloading_stiffness_ratio": 4}}]})");
  auto r = testing::run_cli({"effects", "--protocol-for", (dir / "model.json").string(), "--confining-pressure", "40000",
                             "--particles", "80", "--final-strain", "0.01"});
  REQUIRE(r.exit_code == 0);
  const json p = json::parse(r.out);
  CHECK(p["contact"]["normal_model"] == "edinburgh/stiffness");
  CHECK(p["contact"]["properties"]["UnloadingStiffness"] == 4.0);
  CHECK(p["particles"]["count"] == 80);
  CHECK(p["loading"]["confining_pressure_Pa"] == 40000.0);
  CHECK(p["packing"]["growth_steps"] == 1500);
  CHECK(p["numerics"]["timestep_fraction"].get<double>() == Approx(0.09));  // 0.18 / sqrt(4)
  // A parameter outside its bounds is refused with the model's key path.
  io::write_text(dir / "bad.json", R"({"effects": [{"name": "adhesion", "parameters": {"pull_off_force_N": 5}}]})");
  r = testing::run_cli({"effects", "--protocol-for", (dir / "bad.json").string()});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("effects[0].parameters.pull_off_force_N") && Catch::Contains("[0.001, 1] N"));
  fs::remove_all(dir);
}
