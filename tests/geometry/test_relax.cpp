#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "granevo/error.hpp"
#include "granevo/geometry/cluster.hpp"
#include "granevo/geometry/descriptors.hpp"
#include "granevo/geometry/objectives.hpp"
#include "granevo/geometry/relax.hpp"
#include "granevo/geometry/shapes.hpp"

using namespace granevo::geometry;

namespace {

Blueprint random_blueprint(int n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> theta(0.0, M_PI), phi(-M_PI, M_PI);
  std::vector<double> a;
  for (int k = 1; k < n; ++k) {
    a.push_back(theta(rng));
    a.push_back(phi(rng));
  }
  return Blueprint::from_angles(a);
}

Cluster random_cluster(int n, unsigned seed) { return build_cluster(random_blueprint(n, seed), 0.5); }

double min_distance(const Cluster& c) {
  double d = INFINITY;
  for (int i = 0; i < c.size(); ++i)
    for (int j = i + 1; j < c.size(); ++j) d = std::min(d, (c.centers[i] - c.centers[j]).norm());
  return d;
}

/// The polished cluster as a blueprint: deconstructed, rebuilt, evaluated like any candidate.
double rebuilt_value(const Cluster& c, GeometricObjective o) {
  const Deconstruction d = deconstruct(c);
  REQUIRE(d.exact);
  return geometric_objective(o, build_cluster(d.blueprint, 0.5));
}

}  // namespace

TEST_CASE("relax_compact descends into contact without overlap, and its result is a blueprint", "[unit][geometry]") {
  for (unsigned seed = 1; seed <= 20; ++seed) {
    for (auto o : {GeometricObjective::SumDist, GeometricObjective::SecondMoment}) {
      const Cluster start = random_cluster(7, seed);
      const RelaxResult r = relax_compact(start, o);
      INFO("seed " << seed << " " << to_string(o));
      CHECK(r.value <= geometric_objective(o, start) + 1e-12);
      CHECK(min_distance(r.cluster) >= 1.0 - 1e-12);  // unit diameter
      CHECK(r.contacts >= 6);  // every sphere pressed against another (a star around one on the COM: 6)
      CHECK(r.evaluations > r.iterations);
      CHECK(rebuilt_value(r.cluster, o) == Approx(r.value).epsilon(1e-10));
    }
  }
}

TEST_CASE("relax_compact finds the octahedron under the second moment from any random 6-cluster", "[unit][geometry]") {
  for (unsigned seed = 1; seed <= 10; ++seed) {
    const RelaxResult r = relax_compact(random_cluster(6, seed), GeometricObjective::SecondMoment);
    CHECK(r.value == Approx(3.0).epsilon(1e-10));  // the benchmark's success criterion
    CHECK(r.contacts == 12);
  }
}

TEST_CASE("polish_compact reaches the Sloane optima that defeat CMA-ES in blueprint space", "[unit][geometry]") {
  // Sum of distances, n = 9 (the triaugmented triangular prism, BIPOP alone: 1 of 20 seeds) and
  // second moment, n = 10 (0 of 20): the best of five polished random starts is the optimum.
  struct Case {
    GeometricObjective objective;
    int n;
  };
  for (const Case c : {Case{GeometricObjective::SumDist, 9}, Case{GeometricObjective::SecondMoment, 10}}) {
    const double optimum = *known_optimum(c.objective, c.n);
    double best = INFINITY;
    for (unsigned seed = 1; seed <= 5; ++seed) {
      PolishOptions po;
      po.seed = seed;
      const RelaxResult r = polish_compact(random_cluster(c.n, 100 + seed), c.objective, po);
      best = std::min(best, rebuilt_value(r.cluster, c.objective));
    }
    INFO(to_string(c.objective) << " n = " << c.n);
    CHECK((best - optimum) / optimum < 1e-10);
    CHECK((best - optimum) / optimum > -1e-10);  // nothing below the putative optimum
  }
  CHECK_THROWS_AS(polish_compact(random_cluster(4, 1), GeometricObjective::Ring), granevo::InputError);
}

TEST_CASE("snap closes near-contacts: a bent tetrahedron becomes the regular one, blueprint included", "[unit][geometry]") {
  const Cluster tetra = build_cluster(named_shape("tetra"), 0.5);
  // The fourth sphere's azimuth off by 0.08 rad: it touches one sphere, and misses two.
  auto angles = named_shape("tetra").angles();
  angles[5] += 0.08;
  const Blueprint bent = Blueprint::from_angles(angles);
  REQUIRE(contact_pairs(build_cluster(bent, 0.5)).size() < 6);
  const SnappedBlueprint s = snap_blueprint(bent, 0.5, 0.15);
  CHECK(s.changed);
  CHECK(s.exact);
  CHECK(s.contacts_after == 6);
  CHECK(shape_distance(s.cluster, tetra) < 1e-9);
  // The round trip: the snapped blueprint rebuilds the snapped cluster.
  const Cluster rebuilt = build_cluster(s.blueprint, 0.5);
  for (int i = 0; i < 4; ++i) CHECK((rebuilt.centers[i] - s.cluster.centers[i]).norm() < 1e-12);
  CHECK(deconstruct(rebuilt).exact);
  // A gap wider than the snap leaves the blueprint alone.
  const SnappedBlueprint none = snap_blueprint(bent, 0.5, 0.001);
  CHECK_FALSE(none.changed);
  CHECK(none.blueprint == bent);
}

TEST_CASE("snap turns a nearly closed trimer into the triangle and leaves an open one", "[unit][geometry]") {
  // Outer spheres of a trimer with bond angle a are 2 sin(a/2) d apart: a gap of 0.0353 d at 62 deg, 0.2175 d at 75.
  const SnappedBlueprint closed = snap_blueprint(trimer(62.0 * M_PI / 180.0), 0.5, 0.1);
  CHECK(closed.contacts_after == 3);
  CHECK(describe(closed.cluster).bond_angle_rad.value() == Approx(M_PI / 3).epsilon(1e-12));
  const SnappedBlueprint open = snap_blueprint(trimer(75.0 * M_PI / 180.0), 0.5, 0.1);
  CHECK(open.contacts_after == 2);
  CHECK_FALSE(open.changed);
  CHECK_THROWS_AS(snap_contacts(closed.cluster, 1.5), granevo::InputError);
}

TEST_CASE("snapped random clusters keep the deconstruction round trip", "[unit][geometry]") {
  int changed = 0;
  for (unsigned seed = 1; seed <= 300; ++seed) {
    const int n = 4 + static_cast<int>(seed % 5);
    const SnappedBlueprint s = snap_blueprint(random_blueprint(n, seed), 0.5, 0.2);
    INFO("seed " << seed);
    CHECK(s.contacts_after >= s.contacts_before);
    CHECK(min_distance(s.cluster) >= 1.0 - 1e-12);
    CHECK_NOTHROW(validate_cluster(s.cluster));
    if (!s.changed) continue;
    ++changed;
    CHECK(s.exact);
    const Cluster rebuilt = build_cluster(s.blueprint, 0.5);
    double deviation = 0;
    for (int i = 0; i < n; ++i) deviation = std::max(deviation, (rebuilt.centers[i] - s.cluster.centers[i]).norm());
    CHECK(deviation < 1e-9);
  }
  CHECK(changed > 100);  // with a 0.2 d gap most random clusters have a near-contact
}

TEST_CASE("distinct removals of the compact 5-, 6- and 7-clusters (the paper's rule)", "[unit][geometry]") {
  // The most compact clusters, found by the polish: triangular bipyramid, octahedron, pentagonal bipyramid.
  auto optimum = [](int n) {
    const RelaxResult r = polish_compact(random_cluster(n, 7), GeometricObjective::SecondMoment);
    REQUIRE(r.value == Approx(*known_optimum(GeometricObjective::SecondMoment, n)).epsilon(1e-10));
    return r.cluster;
  };
  const auto five = distinct_removals(optimum(5));
  REQUIRE(five.size() == 2);  // an apex (-> tetrahedron) or an equatorial sphere (-> 5-contact rhombus)
  std::vector<int> contacts;
  for (const auto& r : five) contacts.push_back(static_cast<int>(contact_pairs(r.cluster, 1e-7).size()));
  std::sort(contacts.begin(), contacts.end());
  CHECK(contacts == std::vector<int>{5, 6});
  CHECK(five[0].removed.size() + five[1].removed.size() == 5);
  const auto six = distinct_removals(optimum(6));
  REQUIRE(six.size() == 1);  // every sphere of the octahedron is alike: the square pyramid
  CHECK(contact_pairs(six[0].cluster, 1e-7).size() == 8);
  CHECK(six[0].removed.size() == 6);
  const auto seven = distinct_removals(optimum(7));
  CHECK(seven.size() == 2);  // an apex or an equatorial sphere of the pentagonal bipyramid
}
