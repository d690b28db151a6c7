#pragma once
/// Named particle shapes as blueprints, for the command line and tests.
///   auto bp = named_shape("tetra");        // regular tetrahedron
///   auto t  = trimer(2.0);                 // trimer with bond angle 2 rad
#include <string>
#include <vector>

#include "granevo/geometry/blueprint.hpp"
#include "granevo/geometry/cluster.hpp"

namespace granevo::geometry {

/// A trimer whose bond angle (at the middle sphere, placed at the origin) is alpha, in
/// [pi/3, pi]: pi/3 is the triangle, pi the straight rod. Throws InputError outside.
[[nodiscard]] Blueprint trimer(double bond_angle_rad);

/// "sphere", "dimer", "rod3", "tri" (triangle trimer), "tetra", "rodN" (N spheres in a line,
/// N >= 2), "trimer:ALPHA" (bond angle ALPHA in degrees). Throws InputError listing the
/// names for anything else.
[[nodiscard]] Blueprint named_shape(const std::string& name);

/// One shape obtained by removing a sphere from a cluster, with every sphere whose removal
/// gives the same shape (up to rotation, reflection and sphere order).
struct Removal {
  Cluster cluster;           ///< the remaining spheres, in the input's coordinates
  std::vector<int> removed;  ///< input indices whose removal gives this shape (lowest first)
};

/// The distinct connected shapes left by removing one sphere (the paper's rule for the
/// stiffest n-cluster: the most compact (n+1)-cluster minus one sphere). Removals that
/// disconnect the cluster are skipped; shapes within `tolerance` (in d, shape_distance) are
/// one. Ordered by the lowest removed index. Throws InputError for an invalid cluster.
[[nodiscard]] std::vector<Removal> distinct_removals(const Cluster& cluster, double tolerance = 1e-6);

/// The names accepted by named_shape, for help texts.
[[nodiscard]] std::vector<std::string> shape_names();

}  // namespace granevo::geometry
