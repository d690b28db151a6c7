// The effects of issue 15 on the engine ([dem], 64 triangle trimers, 1 % strain, 2 seeds with
// common random numbers): each one, switched on, moves the curve in the direction its
// description and docs/effects.md state, and LIGGGHTS accepts its model on multisphere clumps.
// The numbers each case prints (modulus over 0-0.25 %, largest deviator, volumetric strain at
// the end; mean of the seeds) are the ones docs/effects.md reports.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numeric>
#include <optional>
#include <sstream>

#include "granevo/calibration/comparison.hpp"
#include "granevo/calibration/liggghts_simulator.hpp"
#include "granevo/dem/deck.hpp"
#include "granevo/dem/triaxial.hpp"
#include "granevo/geometry/shapes.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
using namespace granevo::calibration;
namespace fs = std::filesystem;

namespace {

constexpr double kStrain = 0.01;

Experiment trimers(double pressure_Pa, const std::string& id, double sphere_radius_m = 0.0025) {
  Experiment e;
  e.id = id;
  e.shape = geometry::build_cluster(geometry::named_shape("tri"), sphere_radius_m);
  e.confining_pressure_Pa = pressure_Pa;
  e.n_particles = 64;
  e.strain_rate_per_s = 2.0;
  e.file = id + ".csv";
  for (int k = 0; k <= 20; ++k) {
    e.curve.axial_strain.push_back(kStrain * k / 20.0);
    e.curve.axial_stress_Pa.push_back(pressure_Pa);
  }
  return e;
}

ModelSpec fast_base() {
  ModelSpec m;
  m.protocol = {{"packing", {{"growth_steps", 1500}}}};
  // The simulator runs 2 % past the last point; stop at the last point itself.
  return m;
}

struct Measured {
  double modulus_Pa = 0, peak_Pa = 0, volumetric = 0;  // means over the seeds
  int replicates = 0;
  double core_seconds = 0;
};

Measured measure(const Simulation& s, double pressure_Pa) {
  Measured m;
  m.replicates = static_cast<int>(s.replicates.size());
  m.core_seconds = s.core_seconds;
  for (const auto& c : s.replicates) {
    const auto q = deviator_stress(c, pressure_Pa);
    double peak = 0, vol = 0;
    for (std::size_t i = 0; i < q.size(); ++i)
      if (c.axial_strain[i] <= kStrain + 1e-9) {
        peak = std::max(peak, q[i]);
        vol = c.volumetric_strain.empty() ? 0.0 : c.volumetric_strain[i];
      }
    m.modulus_Pa += least_squares_modulus()(c.axial_strain, q).value_or(NAN) / m.replicates;
    m.peak_Pa += peak / m.replicates;
    m.volumetric += vol / m.replicates;
  }
  return m;
}

struct Case {
  Measured base, on;
  double change_modulus() const { return on.modulus_Pa / base.modulus_Pa - 1; }
  double change_peak() const { return on.peak_Pa / base.peak_Pa - 1; }
  double change_volumetric() const { return on.volumetric - base.volumetric; }  // compaction positive
};

// `reference`: the model the effect is compared with, the stock one unless given. An effect that
// acts only after the packing (adhesion, capillary) but changes LIGGGHTS'
// contact model is compared with itself at a negligible value: the deck is then the same up to
// the after_packing hook, so the packings are identical and the change is the effect's alone
// (against the stock model they drift apart chaotically: different neighbour lists).
Case run_case(LiggghtsSimulator& sim, const Experiment& x, const EffectSetting& effect, const std::vector<std::uint64_t>& seeds,
              const std::optional<EffectSetting>& reference = std::nullopt) {
  Case c;
  const Simulation base = sim.simulate(x, reference ? fast_base().with(*reference) : fast_base(), seeds);
  const Simulation on = sim.simulate(x, fast_base().with(effect), seeds);
  for (const auto& f : on.failures) WARN(effect.effect << " seed " << f.seed << ": " << f.message);
  c.base = measure(base, x.confining_pressure_Pa);
  c.on = measure(on, x.confining_pressure_Pa);
  char line[400];
  std::snprintf(line, sizeof line,
                "%s%s at %.0f kPa: modulus %.3g -> %.3g MPa (%+.0f %%), peak deviator %.3g -> %.3g kPa (%+.0f %%), "
                "volumetric strain at %.1f %% %.3f -> %.3f %% (%+.3f), %.1f core-s for the effect's runs",
                effect.effect.c_str(), reference ? " (against itself at a negligible value)" : "", x.confining_pressure_Pa / 1e3, c.base.modulus_Pa / 1e6, c.on.modulus_Pa / 1e6,
                100 * c.change_modulus(), c.base.peak_Pa / 1e3, c.on.peak_Pa / 1e3, 100 * c.change_peak(), 100 * kStrain,
                100 * c.base.volumetric, 100 * c.on.volumetric, 100 * c.change_volumetric(), c.on.core_seconds);
  WARN(line);
  return c;
}

fs::path scratch(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("granevo_effects_dem_" + name);
  fs::remove_all(p);
  return p;
}

LiggghtsSimulator simulator(const fs::path& dir) {
  LiggghtsSimulatorOptions o;
  o.work_dir = dir;
  o.jobs = 2;
  return LiggghtsSimulator(load_effect_library(), o);
}

// Two spheres of the experiment's particle, no integration: sphere 2 is moved along z through
// `gaps` (surface separation, negative = overlap) and the normal force on it is read after each
// step, with the property and pair_style lines of the triaxial deck that `model` renders, those
// of its setup and then of its "packed" stage (so the effect's own fragment output, hooks
// included, is what LIGGGHTS sees). Returns (gap, force) pairs.
std::vector<std::pair<double, double>> two_spheres(const ModelSpec& model, const std::vector<double>& gaps, const fs::path& dir) {
  LiggghtsSimulatorOptions o;
  o.work_dir = dir;
  const LiggghtsSimulator sim(load_effect_library(), o);
  const Experiment x = trimers(40e3, "pair");
  const dem::TriaxialProtocol p = sim.protocol_for(x, model);
  const dem::Particle particle = LiggghtsSimulator::particle_for(x);
  const dem::Deck deck = dem::render_triaxial_deck(dem::default_triaxial_template(), "t",
                                                   {p, particle, dem::design_cell(p, particle), dem::derive_seeds(1, 0), "/tmp/r"});
  const double R = p.particles.sphere_radius_m;
  std::string text = "units si\natom_style sphere\natom_modify map array\nboundary f f f\nnewton off\n"
                     "communicate single vel yes\nregion box block -0.02 0.02 -0.02 0.02 -0.02 0.04 units box\n"
                     "create_box 3 box\nneighbor 0.002 bin\nneigh_modify delay 0\n";
  std::istringstream setup(deck.stage("setup")->text);
  for (std::string line; std::getline(setup, line);)
    if (line.rfind("fix", 0) == 0 && line.find("property/global") != std::string::npos) text += line + "\n";
    else if (line.rfind("pair_style", 0) == 0) text += line + "\npair_coeff * *\n";
  char buf[256];
  std::snprintf(buf, sizeof buf, "timestep 1e-7\ncreate_atoms 1 single 0 0 0 units box\ncreate_atoms 1 single 0 0 %.12g units box\n",
                2 * R + gaps.front());
  text += buf;
  std::snprintf(buf, sizeof buf, "set atom * diameter %.12g density %.12g\n", 2 * R, p.particles.density_kg_per_m3);
  text += buf;
  text += "group top id 2\nvariable f equal fz[2]\nthermo 1000000\nrun 1\n";
  // As the deck does once the sample is packed: the properties its "packed" stage (re)defines,
  // including the effects' after_packing hook text.
  std::istringstream packed(deck.stage("packed")->text);
  for (std::string line; std::getline(packed, line);)
    if (line.rfind("fix", 0) == 0 && line.find("property/global") != std::string::npos) text += line + "\n";
  text += "run 1\n";  // a run with its setup: LIGGGHTS reads the redefined properties (the engine re-initialises after a stage too)
  for (std::size_t i = 1; i < gaps.size(); ++i) {
    std::snprintf(buf, sizeof buf, "displace_atoms top move 0 0 %.12g units box\nrun 1 pre no post no\nprint \"F %.12g ${f}\"\n",
                  gaps[i] - gaps[i - 1], gaps[i]);
    text += buf;
  }
  fs::create_directories(dir);
  io::write_text(dir / "pair.in", text);
  const char* env = std::getenv("GRANEVO_LIGGGHTS");
  const std::string command = std::string("'") + (env && *env ? env : "liggghts") + "' -log none -echo none -in '" +
                              (dir / "pair.in").string() + "' 2>&1";
  std::vector<std::pair<double, double>> out;
  std::string all;
  if (FILE* pipe = ::popen(command.c_str(), "r")) {
    char line[4096];
    while (std::fgets(line, sizeof line, pipe)) {
      all += line;
      double g = 0, f = 0;
      if (std::sscanf(line, "F %lf %lf", &g, &f) == 2) out.emplace_back(g, f);
    }
    ::pclose(pipe);
  }
  INFO(all.substr(all.size() > 3000 ? all.size() - 3000 : 0));
  REQUIRE(out.size() == gaps.size() - 1);
  return out;
}

}  // namespace

TEST_CASE("the installed LIGGGHTS applies each contact law as the effects describe it (two spheres)", "[dem][calibration]") {
  // Milliseconds each: the liggghts executable on a two-sphere deck, the effects' own properties.
  const fs::path dir = scratch("pair");
  const double R = 0.0025, kn = 2 * M_PI * 70e6 * R;
  SECTION("capillary: 2 pi R* gamma cos(theta) at contact, a bridge across small gaps, rupture at (1 + theta/2) V^(1/3)") {
    const double gamma = 0.072, f0 = 2 * M_PI * (R / 2) * gamma;
    const double rupture = std::cbrt(0.05 * 2 * 0.01 * 4.0 / 3.0 * M_PI * R * R * R);
    const auto f = two_spheres(ModelSpec{}.with({"capillary", {{"surface_tension_N_per_m", gamma}}}),
                               {6e-4, 1.05 * rupture, 0.9 * rupture, 1e-5, -1e-6, -2e-6, 1e-5, 1.05 * rupture}, dir);
    CHECK(f[0].second == 0.0);                        // approaching, beyond the rupture gap: no bridge yet
    CHECK(f[1].second < 0.0);                         // within it: a bridge forms (washino: without contact)
    CHECK(f[1].second > -0.3 * f0);                   // weak at that gap
    CHECK(f[2].second == Approx(-f0).epsilon(0.2));   // near contact: about F0 (Rabinovich: 1.13 F0 at 10 um)
    // In contact: the spring minus F0 (1 + |delta| sqrt(pi R* / (2 V))), Rabinovich's overlap term.
    const double V = 0.05 * 2 * 0.01 * 4.0 / 3.0 * M_PI * R * R * R, grow = std::sqrt(M_PI * (R / 2) / (2 * V));
    CHECK(f[3].second - kn * 1e-6 == Approx(-f0 * (1 + 1e-6 * grow)).epsilon(1e-3));
    CHECK(f[4].second - kn * 2e-6 == Approx(-f0 * (1 + 2e-6 * grow)).epsilon(1e-3));
    CHECK(f[6].second == 0.0);  // pulled apart past the rupture gap: broken
    WARN("capillary, water on 2.5 mm spheres: " << -(f[3].second - kn * 1e-6) * 1e3 << " mN at contact (2 pi R* gamma = "
                                                << f0 * 1e3 << " mN), " << -f[2].second * 1e3 << " mN at a 10 um gap");
  }
  SECTION("adhesion: the stock spring minus a constant pull-off force") {
    const auto f = two_spheres(ModelSpec{}.with({"adhesion", {{"pull_off_force_N", 0.05}}}), {1e-6, -1e-6, -3e-6, -1e-6, -2e-7, 1e-6}, dir);
    CHECK(f[0].second == Approx(kn * 1e-6 - 0.05).epsilon(1e-6));
    CHECK(f[1].second == Approx(kn * 3e-6 - 0.05).epsilon(1e-6));
    CHECK(f[2].second == Approx(kn * 1e-6 - 0.05).epsilon(1e-6));  // unloading along the same spring
    CHECK(f[3].second == Approx(kn * 2e-7 - 0.05).epsilon(1e-6));  // net attraction near zero overlap
    CHECK(f[4].second == 0.0);                                     // apart: no range
  }
  SECTION("elastic_plastic: loading on k1 = k_n, unloading and reloading on k2 = 4 k1 towards a plastic overlap") {
    const auto f = two_spheres(ModelSpec{}.with({"elastic_plastic", {{"unloading_stiffness_ratio", 4.0}}}),
                               {1e-6, -2e-6, -4e-6, -3.5e-6, -3.75e-6, -4e-6, -4.5e-6, -3.5e-6, -3e-6}, dir);
    CHECK(f[0].second == Approx(kn * 2e-6).epsilon(1e-6));
    CHECK(f[1].second == Approx(kn * 4e-6).epsilon(1e-6));
    CHECK(f[2].second == Approx(kn * 4e-6 - 4 * kn * 0.5e-6).epsilon(1e-6));   // unloading on k2
    CHECK(f[3].second == Approx(kn * 4e-6 - 4 * kn * 0.25e-6).epsilon(1e-6));  // reloading on k2
    CHECK(f[5].second == Approx(kn * 4.5e-6).epsilon(1e-6));                   // past the old maximum: k1 again
    CHECK(f[6].second == Approx(kn * 4.5e-6 - 4 * kn * 1e-6).epsilon(1e-6));
    CHECK(f[7].second == 0.0);  // below the plastic overlap 0.75 x 4.5 um: no force, still overlapping
  }
  if (!std::getenv("GRANEVO_KEEP_TEST_FILES")) fs::remove_all(dir);
}

TEST_CASE("effects on the engine at 40 kPa: softer contacts, a looser packing", "[dem][calibration]") {
  // One experiment id: every model sees the same packing seeds (the packings themselves differ:
  // both effects act while the sample is packed).
  const fs::path dir = scratch("p040k");
  LiggghtsSimulator sim = simulator(dir);
  const Experiment x = trimers(40e3, "tri_p040k");
  const std::vector<std::uint64_t> seeds{1, 2};
  const Case ks = run_case(sim, x, {"contact_stiffness", {{"yield_stress_Pa", 1e7}}}, seeds);
  const Case pf = run_case(sim, x, {"packing_friction", {{"coefficient", 0.3}}}, seeds);
  for (const Case* c : {&ks, &pf}) REQUIRE(c->on.replicates == 2);
  // 7 times softer springs: a softer small-strain response and more compaction.
  CHECK(ks.change_modulus() < -0.15);
  CHECK(ks.change_volumetric() > 0.0005);
  // Packed with friction 0.3 instead of 0.1: a looser sample, weaker, softer, compacting more.
  CHECK(pf.change_peak() < -0.1);
  CHECK(pf.change_volumetric() > 0.0005);
  fs::remove_all(dir);
}

TEST_CASE("effects on the engine: elastic-plastic contacts stiffen an unload-reload cycle", "[dem][calibration]") {
  // The cycle (0.05 % strain amplitude at 0.3 %) unloads the contacts along k2 = 4 k1.
  const fs::path dir = scratch("cycle");
  LiggghtsSimulatorOptions o;
  o.work_dir = dir;
  const LiggghtsSimulator sim(load_effect_library(), o);
  Experiment x = trimers(40e3, "tri_p040k");
  x.curve.axial_strain = {0.0, 0.004};
  x.curve.axial_stress_Pa = {40e3, 40e3};
  ModelSpec cycle = fast_base();
  // At the sample's own strain rate (rate_rule strain-rate): under the platen-speed rule this
  // 64-clump sample compresses ~3x faster and with k2 = 4 k1 its platens disagree by 17 %.
  cycle.protocol["loading"] = {{"rate_rule", "strain-rate"},
                               {"unload_reload", {{"enabled", true}, {"at_strain", 0.003}, {"amplitude", 0.0005}}}};
  const dem::Particle particle = LiggghtsSimulator::particle_for(x);
  double base = 0, plastic = 0, core = 0;
  for (std::uint64_t seed : {1, 2}) {
    for (bool on : {false, true}) {
      const ModelSpec m = on ? cycle.with({"elastic_plastic", {{"unloading_stiffness_ratio", 4.0}}}) : cycle;
      dem::RunOptions run;
      run.run_dir = dir / ((on ? "ep_" : "base_") + std::to_string(seed));
      run.isolated = true;
      const dem::TriaxialResult r = dem::run_triaxial(particle, sim.protocol_for(x, m), seed, run);
      INFO(r.message);
      REQUIRE(r.ok());
      REQUIRE(std::isfinite(r.moduli.unload_reload_Pa));
      (on ? plastic : base) += r.moduli.unload_reload_Pa / 2;
      core += r.core_seconds;
    }
  }
  WARN("unload-reload modulus at 40 kPa: " << base / 1e6 << " MPa stock, " << plastic / 1e6 << " MPa with k2/k1 = 4 ("
                                           << 100 * (plastic / base - 1) << " %), " << core << " core-s");
  CHECK(plastic > 1.3 * base);
  fs::remove_all(dir);
}

TEST_CASE("effects on the engine: adhesion with a force scale at 20 kPa", "[dem][calibration]") {
  const fs::path dir = scratch("adhesion");
  LiggghtsSimulator sim = simulator(dir);
  const Case c = run_case(sim, trimers(20e3, "tri_p020k"), {"adhesion", {{"pull_off_force_N", 0.2}}}, {1, 2},
                          EffectSetting{"adhesion", {{"pull_off_force_N", 0.001}}});
  REQUIRE(c.on.replicates == 2);
  CHECK(c.change_peak() > 0.1);
  fs::remove_all(dir);
}

TEST_CASE("effects on the engine: capillary bridges on clumps at low confinement", "[dem][calibration]") {
  // Bridges matter where F0 = 2 pi R* gamma is not negligible against the contact forces (about
  // p d^2): 0.8 mm spheres at 5 kPa with gamma = 0.5 N/m give F0 / (p d^2) = 0.1 (the stock
  // 2.5 mm spheres: 0.03, and +3 % in docs/effects.md). 1.5 /s keeps the inertial number at 1.2e-3.
  const fs::path dir = scratch("capillary");
  LiggghtsSimulator sim = simulator(dir);
  Experiment x = trimers(5e3, "tri_p005k", 0.0008);
  x.strain_rate_per_s = 1.5;
  const Case c = run_case(sim, x, {"capillary", {{"surface_tension_N_per_m", 0.5}}}, {1, 2},
                          EffectSetting{"capillary", {{"surface_tension_N_per_m", 0.01}}});
  REQUIRE(c.on.replicates == 2);
  // A strength intercept: a stiffer and stronger sample (measured +7-8 % modulus, +6-8 % peak).
  CHECK(c.change_modulus() > 0.03);
  CHECK(c.change_peak() > 0.03);
  fs::remove_all(dir);
}
