#pragma once
/// Moves of a cluster's spheres in Cartesian space, outside the blueprint's build rule: a local
/// descent of a compactness objective with hard-sphere contacts (the "polish" of the cluster
/// benchmark), and the snap that closes near-contacts into contacts (multi-contact shapes for
/// the campaigns). Both end in a cluster whose deconstruction rebuilds it, so the result is
/// again a blueprint. docs/geometry.md, "Relaxation and snapping".
///   auto r = relax_compact(build_cluster(bp, 0.5), GeometricObjective::SumDist);
///   auto s = snap_blueprint(bp, 0.5, 0.15);   // s.blueprint rebuilds s.cluster (s.exact)
#include <cstdint>
#include <limits>
#include <vector>

#include "granevo/geometry/blueprint.hpp"
#include "granevo/geometry/cluster.hpp"
#include "granevo/geometry/objectives.hpp"

namespace granevo::geometry {

struct RelaxOptions {
  /// Newton iterations allowed in all (penalty stages and multiplier updates together).
  int max_iterations = 400;
  /// Stop when the step moves no centre by more than this times d.
  double step_tolerance = 1e-14;
};

struct RelaxResult {
  Cluster cluster;        ///< the relaxed centres: contacts exact to ~1e-12 d, no overlap
  double value = 0.0;     ///< the objective of `cluster`
  int iterations = 0;     ///< Newton iterations used
  /// Objective evaluations spent, counted as a finite-difference code would pay them: one per
  /// value, 1 + 3n per gradient-and-Hessian (the honest currency of the cluster benchmark).
  long evaluations = 0;
  int contacts = 0;       ///< contact pairs of the result (to 1e-9 d)
};

/// Minimises sum-dist or second-moment over the sphere centres subject to |c_i - c_j| >= d,
/// from `start` (a local descent: the nearest local minimum of the packing problem, where
/// spheres may roll over each other, which the blueprint's angles do not allow). A penalty
/// continuation brings the spheres into contact, an augmented Lagrangian makes the contacts
/// exact. The start may overlap or fall apart (the objective pulls the spheres together);
/// the result is checked by whoever deconstructs it. Throws InputError for another objective
/// or non-finite centres.
[[nodiscard]] RelaxResult relax_compact(const Cluster& start, GeometricObjective objective,
                                        const RelaxOptions& options = {});

struct PolishOptions {
  /// Basin-hopping moves after the two descents: every centre kicked by a random vector
  /// uniform in a ball of kick x d, relaxed again, kept if lower (Wales & Doye 1997, at zero
  /// temperature).
  int hops = 10;
  double kick = 0.7;
  std::uint64_t seed = 1;
  /// Stop as soon as the value is at or below this.
  double target = -std::numeric_limits<double>::infinity();
  RelaxOptions relax;
};

/// A global polish of a compact cluster in Cartesian space: relax_compact under the objective,
/// and under the other compactness objective first (sum-dist <-> second-moment, whose local
/// minima lie elsewhere), the lower of the two, then `hops` basin-hopping moves from it. The
/// result's `evaluations` counts every descent. Throws InputError for another objective.
[[nodiscard]] RelaxResult polish_compact(const Cluster& start, GeometricObjective objective,
                                         const PolishOptions& options = {});

struct SnapResult {
  Cluster cluster;             ///< the snapped centres: every closed pair at exactly d (to ~1e-13 d)
  int contacts_before = 0;     ///< contacts (to 1e-9 d) of the input
  int contacts_after = 0;      ///< of the result
  double max_displacement = 0; ///< largest centre move, in units of d (after removing a common translation)
  bool changed = false;        ///< some near-contact was closed
};

/// Closes every near-contact: pairs with a gap below gap_fraction * d are brought into
/// contact while the existing contacts are kept and no pair overlaps; the centres move as
/// little as a Gauss-Newton minimum-norm solution allows. A set of pairs that cannot all touch
/// (e.g. a fourth neighbour where three fill the space) loses its widest gap and is tried again.
/// gap_fraction 0 returns the input. Throws InputError for an invalid cluster or a gap_fraction
/// outside [0, 1].
[[nodiscard]] SnapResult snap_contacts(const Cluster& cluster, double gap_fraction);

struct SnappedBlueprint {
  Blueprint blueprint;         ///< rebuilds `cluster` by the build rule (when exact)
  Cluster cluster;             ///< the snapped cluster, in the rebuilt pose (sphere 0 at the origin)
  int contacts_before = 0;
  int contacts_after = 0;
  bool changed = false;        ///< the snap closed at least one contact
  bool exact = true;           ///< the blueprint rebuilds the snapped cluster to 1e-9 d
};

/// Builds the blueprint, snaps its near-contacts and deconstructs the result into a blueprint
/// that rebuilds it. When nothing snaps (or the snapped cluster has no exact deconstruction)
/// the input blueprint is returned unchanged with its own cluster.
[[nodiscard]] SnappedBlueprint snap_blueprint(const Blueprint& blueprint, double sphere_radius, double gap_fraction);

}  // namespace granevo::geometry
