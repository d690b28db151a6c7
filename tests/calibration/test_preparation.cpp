// The packing-friction search against a fake packing function (phi falling with the packing
// friction, with a seed scatter): brackets, unreachable targets named with the reachable
// range, failures, caching on disk and reuse by later targets and derived models; the model's
// "preparation" key and the packing-relevant part of a protocol.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdint>
#include <filesystem>

#include "granevo/calibration/effect.hpp"
#include "granevo/calibration/preparation.hpp"
#include "granevo/error.hpp"
#include "granevo/geometry/shapes.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
using namespace granevo::calibration;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

// A packing that gets looser with friction, like the engine's (docs/calibration.md):
// phi(0) = 0.545, phi(0.25) = 0.476, curved; each seed adds a fixed offset of a few 1e-3.
double true_phi(double mu) { return 0.545 - 0.36 * mu + 0.33 * mu * mu; }

struct FakePacking {
  int calls = 0;
  double scatter = 0.0015;
  PackingProbe operator()(double mu) {
    ++calls;
    PackingProbe p;
    p.friction = mu;
    p.core_seconds = 3.0;
    for (int seed : {1, 2}) p.packing_fractions.push_back(true_phi(mu) + scatter * (seed == 1 ? 1.0 : -0.6));
    return p;
  }
};

// A standard normal draw (Box-Muller on a 64-bit LCG): reproducible noise for the searches.
double standard_normal(std::uint64_t& state) {
  auto u = [&] {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return (static_cast<double>(state >> 11) + 0.5) * 0x1.0p-53;
  };
  const double a = u(), b = u();
  return std::sqrt(-2.0 * std::log(a)) * std::cos(2.0 * M_PI * b);
}

fs::path scratch(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("granevo_prep_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

}  // namespace

TEST_CASE("the packing friction search brackets the target and stops within tolerance", "[unit][calibration]") {
  PreparationOptions o;
  for (double target : {0.492, 0.530, 0.500, 0.478}) {
    INFO("target " << target);
    FakePacking fake;
    const PreparationResult r = find_packing_friction(target, 0.1, 0.0, 0.25, o, std::ref(fake));
    CHECK(r.status == "matched");
    REQUIRE(r.packing_fraction);
    CHECK(std::fabs(*r.packing_fraction - target) <= o.tolerance);
    // The fake's mean over its two seeds is true_phi + 0.2 x scatter: the friction found gives
    // the target within the tolerance on the fake's own curve too.
    CHECK(std::fabs(true_phi(r.friction) + 0.0003 - target) <= o.tolerance + 1e-9);
    CHECK(r.new_probes == fake.calls);
    CHECK(r.new_probes <= 5);
    CHECK(r.core_seconds == Approx(3.0 * fake.calls));
    CHECK(r.curve.probes.size() == static_cast<std::size_t>(fake.calls));
  }
}

TEST_CASE("a target the friction cannot reach is refused with the reachable range", "[unit][calibration]") {
  PreparationOptions o;
  {
    FakePacking fake;
    const PreparationResult r = find_packing_friction(0.60, 0.1, 0.0, 0.25, o, std::ref(fake));
    CHECK(r.status == "unreachable");
    CHECK_FALSE(r.usable());
    REQUIRE(r.densest);
    REQUIRE(r.loosest);
    CHECK(*r.densest == Approx(true_phi(0.0) + 0.0003));
    CHECK(*r.loosest == Approx(true_phi(0.25) + 0.0003));
    INFO(r.message);
    CHECK(r.message.find("0.6 cannot be reached") != std::string::npos);
    CHECK(r.message.find("denser than friction 0") != std::string::npos);
    CHECK(r.message.find("reachable 0.4759 to 0.5453") != std::string::npos);
  }
  {
    FakePacking fake;
    const PreparationResult r = find_packing_friction(0.43, 0.1, 0.0, 0.25, o, std::ref(fake));
    CHECK(r.status == "unreachable");
    INFO(r.message);
    CHECK(r.message.find("looser than friction 0.25") != std::string::npos);
    CHECK(r.message.find("reachable") != std::string::npos);
  }
  // Within the tolerance of a bound is still reachable: the bound's probe is the answer, "nearest"
  // because two packings know phi there only to 0.0021 (the seeds' scatter floor), with the
  // key that widens the range.
  {
    FakePacking fake;
    const PreparationResult r = find_packing_friction(true_phi(0.0) + 0.0003 + 0.0015, 0.1, 0.0, 0.25, o, std::ref(fake));
    CHECK(r.usable());
    CHECK(r.status == "nearest");
    CHECK(r.friction == 0.0);
    INFO(r.message);
    CHECK(r.message.find("the target is at the end of the reachable range: packing friction 0 packs at") == 0);
    CHECK(r.message.find("min_packing_friction widens the range") != std::string::npos);
  }
}

TEST_CASE("failed probes end the search with a message", "[unit][calibration]") {
  auto failing = [](double mu) {
    PackingProbe p;
    p.friction = mu;
    p.packing_fractions = {std::nan(""), std::nan("")};
    return p;
  };
  const PreparationResult r = find_packing_friction(0.5, 0.1, 0.0, 0.25, {}, failing);
  CHECK(r.status == "failed");
  CHECK(r.message.find("every packing probe at packing friction 0.1 failed") != std::string::npos);
  // One failed seed of two: the other one counts.
  int call = 0;
  auto half = [&](double mu) {
    PackingProbe p;
    p.friction = mu;
    p.packing_fractions = {true_phi(mu), (call++ % 2) ? std::nan("") : true_phi(mu)};
    return p;
  };
  const PreparationResult h = find_packing_friction(0.5, 0.1, 0.0, 0.25, {}, half);
  CHECK(h.status == "matched");
}

TEST_CASE("a known curve is reused: no new probe for a target it already brackets closely", "[unit][calibration]") {
  PreparationOptions o;
  FakePacking fake;
  const PreparationResult first = find_packing_friction(0.492, 0.1, 0.0, 0.25, o, std::ref(fake));
  REQUIRE(first.status == "matched");
  const int probes_first = fake.calls;
  // The same target again: answered from the curve.
  const PreparationResult again = find_packing_friction(0.492, 0.1, 0.0, 0.25, o, std::ref(fake), &first.curve);
  CHECK(again.status == "matched");
  CHECK(again.new_probes == 0);
  CHECK(again.friction == first.friction);
  CHECK(fake.calls == probes_first);
  // Another target inside the known bracket needs fewer probes than from scratch.
  FakePacking fresh;
  (void)find_packing_friction(0.505, 0.1, 0.0, 0.25, o, std::ref(fresh));
  const int before = fake.calls;
  const PreparationResult other = find_packing_friction(0.505, 0.1, 0.0, 0.25, o, std::ref(fake), &first.curve);
  CHECK(other.status == "matched");
  CHECK(fake.calls - before < fresh.calls);
}

TEST_CASE("a derived search probes the base friction once and corrects by one secant step", "[unit][calibration]") {
  PreparationOptions o;
  FakePacking base;
  const PreparationResult b = find_packing_friction(0.500, 0.1, 0.0, 0.25, o, std::ref(base));
  REQUIRE(b.status == "matched");
  auto shifted = [](double shift, int& calls) {
    return [shift, &calls](double mu) {
      ++calls;
      PackingProbe p;
      p.friction = mu;
      p.packing_fractions = {true_phi(mu) + shift + 0.002, true_phi(mu) + shift - 0.002};
      return p;
    };
  };
  // A candidate whose packing is 0.008 denser at every friction (e.g. softer contacts).
  int calls = 0;
  auto denser = shifted(0.008, calls);
  PackingFrictionSearch s(0.500, b.friction, 0.0, 0.25, o, nullptr, b.curve.slope_near(b.friction), o.max_derived_probes);
  CHECK(s.next() == b.friction);
  while (auto f = s.next()) s.tell(denser(*f));
  CHECK(calls == 1);
  CHECK(s.result().status == "predicted");
  CHECK(s.result().usable());
  CHECK(s.result().friction > b.friction);  // a denser packing needs more friction
  CHECK(std::fabs(true_phi(s.result().friction) + 0.008 - 0.500) <= 0.0025);
  // One that agrees with the target within the probe's noise keeps the base friction.
  int calls2 = 0;
  auto same = shifted(0.5 * (0.500 - true_phi(b.friction)), calls2);
  PackingFrictionSearch k(0.500, b.friction, 0.0, 0.25, o, nullptr, b.curve.slope_near(b.friction), o.max_derived_probes);
  while (auto f = k.next()) k.tell(same(*f));
  CHECK(calls2 == 1);
  CHECK(k.result().status == "matched");
  CHECK(k.result().friction == b.friction);
}

TEST_CASE("with probes noisier than the tolerance, the line through them lands near the target", "[unit][calibration]") {
  // Independent seed noise of 0.005 per packing (64-clump samples; 300-clump ones have less).
  PreparationOptions o;
  double sum = 0.0, worst = 0.0;
  int n = 0;
  std::uint64_t state = 12345;
  auto gauss = [&] { return standard_normal(state); };
  for (double target : {0.48, 0.49, 0.50, 0.51, 0.52}) {
    for (int trial = 0; trial < 8; ++trial) {
      auto noisy = [&](double mu) {
        PackingProbe p;
        p.friction = mu;
        for (int k = 0; k < 2; ++k) p.packing_fractions.push_back(true_phi(mu) + 0.005 * gauss());
        return p;
      };
      const PreparationResult r = find_packing_friction(target, 0.1, 0.0, 0.25, o, noisy);
      REQUIRE(r.usable());
      CHECK(r.new_probes <= o.max_probes);
      const double err = std::fabs(true_phi(r.friction) - target);
      sum += err;
      worst = std::max(worst, err);
      ++n;
    }
  }
  INFO("mean |error| " << sum / n << ", worst " << worst);
  // A single 2-seed probe has a standard error of 0.0035; the line through the probes does better.
  CHECK(sum / n < 0.0025);
  CHECK(worst < 0.008);
}

TEST_CASE("the preparation cache survives on disk and ignores a foreign file", "[unit][calibration]") {
  const fs::path dir = scratch("cache");
  const fs::path file = dir / "preparation.json";
  FakePacking fake;
  const PreparationResult r = find_packing_friction(0.50, 0.1, 0.0, 0.25, {}, std::ref(fake));
  {
    PreparationCache cache(file);
    CHECK(cache.size() == 0);
    cache.store("key-a", r.curve, {{"experiment", "tri_p085k"}});
  }
  PreparationCache loaded(file);
  CHECK(loaded.warning().empty());
  REQUIRE(loaded.find("key-a"));
  const PackingCurve c = *loaded.find("key-a");
  REQUIRE(c.probes.size() == r.curve.probes.size());
  for (std::size_t i = 0; i < c.probes.size(); ++i) {
    CHECK(c.probes[i].friction == r.curve.probes[i].friction);
    CHECK(c.probes[i].packing_fractions == r.curve.probes[i].packing_fractions);
  }
  CHECK_FALSE(loaded.find("key-b"));
  // Probes merge by friction.
  PackingProbe extra{0.2, {0.48, 0.49}, 1.0};
  loaded.store("key-a", PackingCurve{{extra}});
  CHECK(PreparationCache(file).find("key-a")->probes.size() == r.curve.probes.size() + (r.curve.at(0.2) ? 0 : 1));
  io::write_text(dir / "foreign.json", "{\"format\": \"something else\"}");
  PreparationCache foreign(dir / "foreign.json");
  CHECK(foreign.size() == 0);
  CHECK(foreign.warning().find("ignored the preparation cache") != std::string::npos);
}

TEST_CASE("the model's preparation key: measured, a number, none, and errors naming the key", "[unit][calibration]") {
  CHECK_FALSE(preparation_spec(nullptr).matches());
  const PreparationSpec measured = preparation_spec(json::object());
  CHECK(measured.target == PreparationSpec::Target::Measured);
  const PreparationSpec value = preparation_spec({{"target_packing_fraction", 0.51}, {"tolerance", 0.003}});
  CHECK(value.target == PreparationSpec::Target::Value);
  CHECK(value.value == 0.51);
  CHECK(value.options.tolerance == 0.003);
  CHECK_FALSE(preparation_spec({{"target_packing_fraction", "none"}}).matches());
  auto error = [](const json& j) {
    try {
      (void)preparation_spec(j, "model.preparation");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  CHECK(error({{"target_packing_fraction", 51}}).find("model.preparation.target_packing_fraction") != std::string::npos);
  CHECK(error({{"target_packing_fraction", "dataset"}}).find("\"measured\"") != std::string::npos);
  CHECK(error({{"tolerence", 0.01}}).find("tolerence") != std::string::npos);
  CHECK(error({{"tolerance", 0.2}}).find("model.preparation.tolerance") != std::string::npos);
  CHECK(error({{"min_packing_friction", 0.3}, {"max_packing_friction", 0.2}}).find("max_packing_friction") != std::string::npos);

  // Experiments: "measured" takes the dataset's phi, and nothing where there is none.
  Experiment with, without;
  with.initial_density = InitialDensity::from_void_ratio(1.0, 0.01);
  CHECK(*measured.target_for(with) == 0.5);
  CHECK_FALSE(measured.target_for(without));
  CHECK(*value.target_for(without) == 0.51);

  // Through the model JSON and back.
  const ModelSpec m = with_matched_preparation(model_from_json({{"protocol", json::object()}}));
  const ModelSpec back = model_from_json(to_json(m));
  CHECK(back.preparation == json{{"target_packing_fraction", "measured"}});
  CHECK_THROWS_WITH(model_from_json({{"preparation", {{"target_packing_fraction", 2}}}}, "m.json"),
                    Catch::Contains("m.json.preparation.target_packing_fraction"));
}

TEST_CASE("the packing-relevant protocol ignores the compression and shear-only settings", "[unit][calibration]") {
  const json a = {{"particles", {{"count", 300}}},
                  {"contact", {{"friction", 0.25}, {"tangential_stiffness_ratio", 0.2}}},
                  {"packing", {{"friction", 0.1}}},
                  {"loading", {{"confining_pressure_Pa", 85e3}, {"final_strain", 0.04}, {"strain_rate_per_s", 1.0}}},
                  {"analysis", {{"window_strain", 0.0025}}},
                  {"deck", {{"fragments", json::array({{{"hook", "setup"}, {"text", "x"}}, {{"hook", "before_shear"}, {"text", "y"}}})}}}};
  json b = a;
  b["loading"]["final_strain"] = 0.001;
  b["loading"]["unload_reload"] = {{"enabled", true}};
  b["contact"]["friction"] = 0.45;
  b["packing"]["friction"] = 0.2;
  b["analysis"]["window_strain"] = 0.001;
  b["deck"]["fragments"][1]["text"] = "z";
  CHECK(packing_protocol(a) == packing_protocol(b));
  json c = a;
  c["contact"]["tangential_stiffness_ratio"] = 0.06;  // changes the packing
  CHECK(packing_protocol(a) != packing_protocol(c));
  json d = a;
  d["loading"]["confining_pressure_Pa"] = 40e3;
  CHECK(packing_protocol(a) != packing_protocol(d));
  json e = a;
  e["deck"]["fragments"][0]["text"] = "w";  // a setup fragment runs before packing
  CHECK(packing_protocol(a) != packing_protocol(e));
}

TEST_CASE("shapes in words", "[unit][calibration]") {
  CHECK(shape_words(geometry::build_cluster(geometry::named_shape("tri"), 0.0025)) == "triangle trimers");
  CHECK(shape_words(geometry::build_cluster(geometry::named_shape("rod3"), 0.0025)) == "straight trimers");
  CHECK(shape_words(geometry::build_cluster(geometry::named_shape("dimer"), 0.0025)) == "dimers");
  CHECK(shape_words(geometry::build_cluster(geometry::named_shape("sphere"), 0.0025)) == "spheres");
  CHECK(shape_words(geometry::build_cluster(geometry::named_shape("trimer:120"), 0.0025)) == "trimers (bond angle 120 deg)");
}

TEST_CASE("two probe seeds that agree by chance do not end the search: the seeds' scatter has a floor", "[unit][calibration]") {
  // The start probe lands 0.0019 from the target and its two seeds agree to 1e-4: its own
  // scatter says it is exact, the floor (0.003 per packing, 0.0021 for two) says it is not,
  // so the search brackets and answers with the line through its probes.
  const double target = true_phi(0.1) - 0.0019;
  auto packing = [&](double mu) {
    PackingProbe p;
    p.friction = mu;
    p.packing_fractions = {true_phi(mu) + 0.00005, true_phi(mu) - 0.00005};
    return p;
  };
  PreparationOptions trusting;
  trusting.seed_sd_floor = 0.0;
  const PreparationResult stopped = find_packing_friction(target, 0.1, 0.0, 0.6, trusting, packing);
  CHECK(stopped.new_probes == 1);
  CHECK(stopped.friction == Approx(0.1));
  const PreparationResult r = find_packing_friction(target, 0.1, 0.0, 0.6, PreparationOptions{}, packing);
  CHECK(r.new_probes > 1);
  CHECK(r.status == "matched");
  CHECK(std::fabs(true_phi(r.friction) - target) < 0.0005);
}

TEST_CASE("at the measured 300-clump seed scatter the search ends beyond 0.005 of its target rarely", "[unit][calibration]") {
  // 2000 searches, phi per packing scattering by 0.0031 (300 triangle trimers, fresh seeds;
  // docs/calibration.md), 2 probe seeds, targets across the reachable range. Without the floor
  // 1.0 % of the searches end beyond 0.005 (a probe whose two seeds agree by chance ends it);
  // with it 0.15 %, for 13 % more probes (3.75 instead of 3.3).
  std::uint64_t state = 987654321;
  auto gauss = [&] { return standard_normal(state); };
  auto tail = [&](const PreparationOptions& o, double& probes) {
    state = 987654321;
    int n = 0, beyond = 0;
    probes = 0.0;
    for (int trial = 0; trial < 2000; ++trial) {
      const double target = 0.46 + 0.07 * (trial % 71) / 70.0;
      auto noisy = [&](double mu) {
        PackingProbe p;
        p.friction = mu;
        for (int k = 0; k < 2; ++k) p.packing_fractions.push_back(true_phi(mu) + 0.0031 * gauss());
        return p;
      };
      const PreparationResult r = find_packing_friction(target, 0.1, 0.0, 0.6, o, noisy);
      REQUIRE(r.usable());
      ++n;
      probes += r.new_probes;
      beyond += std::fabs(true_phi(r.friction) - target) > 0.005;
    }
    probes /= n;
    return static_cast<double>(beyond) / n;
  };
  PreparationOptions trusting;
  trusting.seed_sd_floor = 0.0;
  double probes_trusting = 0.0, probes = 0.0;
  const double before = tail(trusting, probes_trusting);
  const double after = tail(PreparationOptions{}, probes);
  WARN("beyond 0.005: " << before << " without the floor (" << probes_trusting << " probes), " << after << " with it (" << probes
                        << " probes)");
  CHECK(after < before);
  CHECK(after < 0.005);
  CHECK(probes < 1.25 * probes_trusting);
}
