#pragma once
/// The minimisers calibration injects (diagnosis.hpp's Minimiser): granevo::opt's CMA-ES
/// driven ask/tell with a box penalty, and for one parameter a bounded 1-D search (a grid,
/// then golden-section refinement around the best point), which reaches a useful precision
/// in the few evaluations a DEM calibration can afford. Both are deterministic: the same
/// objective values give the same points.
///   Minimiser m = make_minimiser({});                 // auto: 1-D search for d = 1, else CMA-ES
///   CalibrationResult r = calibrate(sim, data, base, {effect}, m, options);
#include <cstdint>
#include <string>

#include "granevo/calibration/diagnosis.hpp"

namespace granevo::calibration {

enum class MinimiserKind {
  Auto,    ///< "auto": line search for one parameter, CMA-ES for more
  Cmaes,   ///< "cmaes": granevo::opt CMA-ES, one batch per generation
  Line,    ///< "line": grid + golden-section refinement (one parameter only)
};
[[nodiscard]] std::string to_string(MinimiserKind k);
[[nodiscard]] MinimiserKind parse_minimiser_kind(const std::string& name, const std::string& where = "minimiser");

struct MinimiserOptions {
  MinimiserKind kind = MinimiserKind::Auto;
  // CMA-ES
  double sigma0 = 0.3;           ///< initial step in the normalised [0, 1] box
  int lambda = 0;                ///< population; 0 = 4 + floor(3 ln d)
  std::uint64_t seed = 1;
  double box_penalty = 1e4;      ///< with_box_penalty weight (objective units per unit squared distance)
  // Line search
  int grid_points = 3;           ///< first batch: this many evenly spaced points on [0, 1], ends included
  bool include_start = true;     ///< also evaluate x0 (the effect off) in the first batch
  double tolerance = 0.01;       ///< stop refining once the bracket around the best point is this narrow
  void validate() const;
};

/// Grid + Brent-style refinement on [0, 1] (x0 has one entry). Batch 1: the grid (and x0); then
/// one point per batch: the vertex of the parabola through the best point and its neighbours
/// when it falls well inside their bracket, else 0.382 of the way into the larger gap next to
/// the best point (golden section).
/// Spends at most `budget` evaluations (fewer once the bracket is below the tolerance).
[[nodiscard]] MinimiserResult line_search(const BatchObjective& objective, const std::vector<double>& x0, int budget,
                                          const MinimiserOptions& options = {});

/// CMA-ES from x0 with sigma0, points outside [0, 1]^d evaluated clamped plus the box
/// penalty; stops at the budget (the last generation may be evaluated only in part).
[[nodiscard]] MinimiserResult cmaes_search(const BatchObjective& objective, const std::vector<double>& x0, int budget,
                                           const MinimiserOptions& options = {});

/// The Minimiser the options select (validated; InputError naming the option).
[[nodiscard]] Minimiser make_minimiser(const MinimiserOptions& options);

}  // namespace granevo::calibration
