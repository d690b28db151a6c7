#include "granevo/geometry/objectives.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "granevo/error.hpp"
#include "granevo/geometry/descriptors.hpp"

namespace granevo::geometry {

GeometricObjective parse_geometric_objective(const std::string& name) {
  if (name == "sum-dist") return GeometricObjective::SumDist;
  if (name == "second-moment") return GeometricObjective::SecondMoment;
  if (name == "max-sum-dist") return GeometricObjective::MaxSumDist;
  if (name == "ring") return GeometricObjective::Ring;
  throw InputError("objective", "must be one of sum-dist, second-moment, max-sum-dist, ring", "'" + name + "'");
}

std::string to_string(GeometricObjective objective) {
  switch (objective) {
    case GeometricObjective::SumDist: return "sum-dist";
    case GeometricObjective::SecondMoment: return "second-moment";
    case GeometricObjective::MaxSumDist: return "max-sum-dist";
    case GeometricObjective::Ring: return "ring";
  }
  return "?";
}

double geometric_objective(GeometricObjective objective, const Cluster& cluster) {
  switch (objective) {
    case GeometricObjective::SumDist: return sum_distances_to_com(cluster);
    case GeometricObjective::SecondMoment: return second_moment(cluster);
    case GeometricObjective::MaxSumDist: return -sum_distances_to_com(cluster);
    case GeometricObjective::Ring: {
      const Eigen::Vector3d com = center_of_mass(cluster);
      std::vector<double> r;
      double mean = 0.0, planar = 0.0;
      for (const auto& c : cluster.centers) {
        r.push_back((c - com).norm());
        mean += r.back();
        planar += std::abs(c.z());
      }
      mean /= cluster.size();
      double var = 0.0;  // two passes: no cancellation at the optimum, where it matters
      for (double x : r) var += (x - mean) * (x - mean);
      return std::sqrt(var / cluster.size()) + planar;
    }
  }
  return 0.0;
}

double periodic_bound_factor(const std::vector<double>& angles, double prefactor) {
  double largest = 0.0;
  for (double a : angles) largest = std::max(largest, std::abs(a));
  const double excess = largest - M_PI;
  return excess > 0.0 ? 1.0 + prefactor * excess * excess : 1.0;
}

double apply_periodic_bound(double value, double factor) { return value >= 0.0 ? value * factor : value / factor; }

double blueprint_objective(GeometricObjective objective, const Blueprint& blueprint, double prefactor) {
  const Cluster cluster = build_cluster(blueprint, 0.5);
  return apply_periodic_bound(geometric_objective(objective, cluster),
                              periodic_bound_factor(blueprint.angles(), prefactor));
}

std::optional<double> known_optimum(GeometricObjective objective, int n) {
  // Unit-diameter spheres; n = 1, 2 exact, 3..7 proven. n = 8..12 are putative optima: the
  // paper-notes table gives 8 decimals (coarser than a 1e-10 success criterion), so these are
  // granevo's BIPOP searches polished to convergence (scripts/bench/opt/refine_references.py,
  // docs/figures/opt/references.json), each rounding to the table's last digit.
  static constexpr std::array<double, 13> sum_dist{0, 0, 1.0, 1.7320508075688772, 2.4494897427831781,
                                                   3.3650439694, 4.2426406871192851, 5.3047162660,
                                                   6.425514819430079, 7.569921442300059, 8.72059954183728,
                                                   9.868260519867878, 10.963144972534096};
  static constexpr std::array<double, 13> moment{0, 0, 0.5, 1.0, 1.5, 2.3333333333333333, 3.0,
                                                 4.1708203932, 5.2891685464484, 6.47474487139159,
                                                 7.956974067969236, 9.45866068088301, 10.70406468847034};
  if (n < 1) return std::nullopt;
  switch (objective) {
    case GeometricObjective::SumDist:
      if (n <= 12) return sum_dist[n];
      return std::nullopt;
    case GeometricObjective::SecondMoment:
      if (n <= 12) return moment[n];
      return std::nullopt;
    case GeometricObjective::MaxSumDist: {
      // Even n: the straight rod (every sphere off the COM, so bending loses at second order;
      // no random or optimised cluster found beats it). Odd n: the middle sphere of a rod sits
      // on the COM, where |c - com| has a kink, so a slight bend gains at first order and the
      // rod is NOT the maximum. n = 3 solved: bond angle 2 acos(1/sqrt 8) = 138.6 deg, 3/sqrt 2.
      if (n == 1) return 0.0;
      if (n == 3) return -3.0 / std::sqrt(2.0);
      if (n % 2 == 1) return std::nullopt;
      double sum = 0.0;
      for (int i = 0; i < n; ++i) sum += std::abs(i - 0.5 * (n - 1));
      return -sum;
    }
    case GeometricObjective::Ring:
      if (n >= 3) return 0.0;
      return std::nullopt;
  }
  return std::nullopt;
}

}  // namespace granevo::geometry
