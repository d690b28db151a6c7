#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>
#include <sstream>

#include "granevo/dem/deck.hpp"
#include "granevo/error.hpp"

using namespace granevo::dem;

namespace {
std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}
}  // namespace

TEST_CASE("the cell has H / D = 2 at the assumed packing fraction", "[unit]") {
  TriaxialProtocol p;
  const Particle tri = Particle::from_shape("tri");
  const CellDesign c = design_cell(p, tri);
  CHECK(c.final_height_m == Approx(2.0 * 2.0 * c.final_apothem_m));
  const double k = c.plates * std::tan(M_PI / c.plates);
  CHECK(k * c.final_apothem_m * c.final_apothem_m * c.final_height_m * p.packing.assumed_packing_fraction ==
        Approx(p.particles.count * 3 * 4.0 / 3.0 * M_PI * std::pow(2.5e-3, 3)));
  CHECK(c.insertion_fraction <= p.packing.insertion_packing_fraction);
  CHECK(c.apothem_m > c.final_apothem_m);
  CHECK(c.insert_radius_m < c.apothem_m);
  CHECK(c.box_half_width_m > c.platen_half_width_m);
  CHECK(c.plate_half_width_m > 1.05 * c.apothem_m * std::tan(M_PI / c.plates));
}

TEST_CASE("polygon of plates: sides and area", "[unit]") {
  const int n = 12;
  std::vector<double> r(n, 0.02);
  for (double s : polygon_sides(r)) CHECK(s == Approx(2 * 0.02 * std::tan(M_PI / n)));
  CHECK(polygon_area(r) == Approx(n * 0.02 * 0.02 * std::tan(M_PI / n)));
  // Moving one plate out by d lengthens its neighbours by d / sin(2 pi / n) and shortens
  // itself by 2 d cos(2 pi / n) / sin(2 pi / n); the area grows by d x its old side less
  // the two corner triangles, d^2 cot(2 pi / n).
  std::vector<double> q = r;
  const double d = 1e-4;
  q[3] += d;
  const auto s0 = polygon_sides(r), s1 = polygon_sides(q);
  const double a = 2 * M_PI / n;
  CHECK(s1[2] - s0[2] == Approx(d / std::sin(a)));
  CHECK(s1[3] - s0[3] == Approx(-2 * d * std::cos(a) / std::sin(a)));
  CHECK(polygon_area(q) - polygon_area(r) == Approx(d * s0[3] - d * d / std::tan(a)).epsilon(1e-9));
  CHECK(plate_normal(3, 12).x() == Approx(0).margin(1e-15));
  CHECK(plate_normal(3, 12).y() == Approx(1));
}

TEST_CASE("seeds are primes above 10000, deterministic and distinct", "[unit]") {
  auto prime = [](std::uint32_t n) {
    for (std::uint32_t d = 2; d * d <= n; ++d)
      if (n % d == 0) return false;
    return n > 1;
  };
  const DeckSeeds a = derive_seeds(7, 0), b = derive_seeds(7, 0), c = derive_seeds(7, 1), d = derive_seeds(8, 0);
  CHECK(a.templates == b.templates);
  CHECK(a.insertion == b.insertion);
  CHECK(a.insertion != c.insertion);
  CHECK(a.insertion != d.insertion);
  for (auto s : {a.templates, a.distribution, a.insertion, c.insertion, d.templates}) {
    CHECK(s > 10000);
    CHECK(prime(s));
  }
}

TEST_CASE("servo admittance does not depend on pressure and scales with 1 / area", "[unit]") {
  TriaxialProtocol p;
  const double g1 = servo_admittance(p, 1e-3);
  p.loading.confining_pressure_Pa = 170e3;
  CHECK(servo_admittance(p, 1e-3) == g1);
  CHECK(servo_admittance(p, 2e-3) == Approx(g1 / 2));
  // The loop gain G x (wall contact stiffness) x dt stays at the stability fraction or below.
  const double contacts = 1e-3 / (2 * M_PI * 2.5e-3 * 2.5e-3);
  CHECK(g1 * contacts * p.normal_stiffness_N_per_m() * p.timestep() <= p.servo.stability_fraction * (1 + 1e-12));
}

TEST_CASE("stage commands join continuation lines and drop comments", "[unit]") {
  DeckStage s{"setup", "# comment\nunits si   # SI\n\nfix a all &\n  nve\nrun 10\n", 5};
  const auto cmds = stage_commands(s);
  REQUIRE(cmds.size() == 3);
  CHECK(cmds[0] == std::pair<int, std::string>{6, "units si   "});
  CHECK(cmds[1].first == 8);
  CHECK(cmds[1].second == "fix a all    nve");
  CHECK(cmds[2].second == "run 10");
}

TEST_CASE("default deck renders every stage, golden file for the format", "[unit]") {
  TriaxialProtocol p;
  p.particles.count = 200;
  p.deck.fragments.push_back({"before_shear", "print \"shear starts\""});
  const Particle tri = Particle::from_shape("tri");
  const CellDesign cell = design_cell(p, tri);
  const Deck deck = render_triaxial_deck(default_triaxial_template(), "triaxial.in.template",
                                         {p, tri, cell, derive_seeds(1, 0), "/run"});
  for (const auto& name : deck_stage_names()) CHECK(deck.stage(name) != nullptr);
  CHECK(deck.text.find("{{") == std::string::npos);
  CHECK(deck.stage("shear")->text.find("print \"shear starts\"") != std::string::npos);
  CHECK(deck.stage("setup")->text.find("fix             side11 all mesh/surface/stress/servo") != std::string::npos);
  CHECK(deck.stage("setup")->text.find("particletemplate/multisphere") != std::string::npos);
  CHECK(deck.stage("setup")->text.find("pair_style      gran model hooke/stiffness tangential history absolute_damping on") !=
        std::string::npos);
  const std::string golden_path = std::string(GRANEVO_SOURCE_DIR) + "/tests/dem/data/triaxial_tri_200.deck";
  if (std::getenv("GRANEVO_UPDATE_GOLDEN")) {
    std::ofstream(golden_path) << deck.text;
  }
  CHECK(deck.text == read_file(golden_path));

  // Spheres take the single-sphere path.
  const Particle sphere;
  const Deck d2 = render_triaxial_deck(default_triaxial_template(), "t", {p, sphere, design_cell(p, sphere), derive_seeds(1, 0), "/run"});
  CHECK(d2.stage("setup")->text.find("particletemplate/sphere") != std::string::npos);
  CHECK(d2.stage("setup")->text.find("fix             integrate all nve/sphere") != std::string::npos);
}

TEST_CASE("contact-model placeholders take effects without recompiling", "[unit]") {
  TriaxialProtocol p;
  p.contact.rolling_model = "epsd2";
  p.contact.properties["coefficientRollingFriction"] = PropertyValue{0.1, 0.0, 0.05, {}};
  p.contact.properties["kn"] = PropertyValue::all(5e5);
  p.packing.friction = 0.05;
  const Particle tri = Particle::from_shape("tri");
  const Deck deck = render_triaxial_deck(default_triaxial_template(), "t",
                                         {p, tri, design_cell(p, tri), derive_seeds(1, 0), "/run"});
  const std::string& setup = deck.stage("setup")->text;
  CHECK(setup.find("gran model hooke/stiffness tangential history rolling_friction epsd2 absolute_damping on") !=
        std::string::npos);
  CHECK(setup.find("property/global coefficientRollingFriction peratomtypepair 3 0.1 0 0.05 0 0 0.05 0.05 0.05 0.05") !=
        std::string::npos);
  CHECK(setup.find("property/global kn peratomtypepair 3 5e+05 5e+05") != std::string::npos);
  CHECK(deck.stage("insert")->text.find("coefficientFriction peratomtypepair 3 0.05 0 0.25") != std::string::npos);
  CHECK(deck.stage("packed")->text.find("coefficientFriction peratomtypepair 3 0.25 0 0.25") != std::string::npos);
}

TEST_CASE("deck templates with bad stages or placeholders are refused before LIGGGHTS runs", "[unit]") {
  TriaxialProtocol p;
  const Particle tri = Particle::from_shape("tri");
  const CellDesign cell = design_cell(p, tri);
  const DeckInputs in{p, tri, cell, derive_seeds(1, 0), "/run"};
  CHECK_THROWS_WITH(render_triaxial_deck("#@stage setup\nunits si\n", "mine.template", in),
                    "mine.template: missing '#@stage insert'");
  CHECK_THROWS_WITH(render_triaxial_deck("#@stage insert\n#@stage setup\n", "mine.template", in),
                    "mine.template: stage 'setup' is repeated or out of order");
  CHECK_THROWS_WITH(render_triaxial_deck("#@stage setup\n{{no_such}}\n", "mine.template", in),
                    "mine.template:2: unknown placeholder '{{no_such}}'");
  const DeckInputs spaced{p, tri, cell, derive_seeds(1, 0), "/my run"};
  CHECK_THROWS_AS(triaxial_context(spaced), granevo::InputError);
}

TEST_CASE("the wall servo's gain keeps a plate stable with up to twice the contacts it assumes", "[unit]") {
  // The loop granevo sets LIGGGHTS' servo up for: each step the plate velocity is
  // G (F* - F) and the force answers through springs and dashpots of `contacts` contacts.
  // A crystallised sphere layer touches a flat wall at 1/(2 sqrt 3 R^2), 1.8x the
  // A/(2 pi R^2) the gain assumes; with the gain's former bound such a plate oscillated in
  // place about its target (seen consolidating sphere packings at 40 kPa).
  const TriaxialProtocol p;
  const double R = p.particles.sphere_radius_m, area = 40 * R * R;
  const double assumed = area / (2 * M_PI * R * R);
  const double k = p.normal_stiffness_N_per_m() * p.walls.stiffness_factor;
  const double gamma = p.damping_Ns_per_m() * p.walls.damping_factor, dt = p.timestep();
  const auto settles = [&](double gain, double contacts) {
    const double target = 10.0;
    double x = 0, v = 0, f = 0;
    for (int step = 0; step < 20000; ++step) {
      v = gain * (target - f);
      x += v * dt;
      f = contacts * (k * std::max(x, 0.0) + gamma * (x > 0 ? v : 0.0));
    }
    return std::abs(f / target - 1) < 1e-3;
  };
  const double g = servo_admittance(p, area);
  CHECK(settles(g, assumed));
  CHECK(settles(g, 1.8 * assumed));
  CHECK(settles(g, 1.95 * assumed));
  CHECK_FALSE(settles(g, 2.2 * assumed));  // the bound is real
  // The former gain: 0.5 min(1 / (n k dt), 1 / (n gamma)) oscillates with 1.8x the contacts.
  const double former = 0.5 * std::min(1 / (assumed * k * dt), 1 / (assumed * gamma));
  CHECK(settles(former, assumed));
  CHECK_FALSE(settles(former, 1.8 * assumed));
}
