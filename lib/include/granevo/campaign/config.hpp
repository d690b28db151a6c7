#pragma once
/// A campaign's configuration (the JSON a user writes; examples/*.json are commented
/// examples): what to optimise, the optimiser, the budget, replicates and seeds, the triaxial
/// protocol. Errors name the key path, the value and what was expected; unknown keys are
/// errors.
///   auto config = CampaignConfig::from_json(io::read_json("examples/evolve_tetrahedron.json"));
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "granevo/geometry/objectives.hpp"

namespace granevo::campaign {

/// What a campaign optimises. DEM objectives are read from the triaxial test of a packing
/// (the Young's modulus, the peak strength, the packing fraction at the start of shear, the
/// dilatancy); geometric ones are the benchmarks of the geometry module (seconds, no
/// LIGGGHTS); "surrogate-stiffest" is a noisy test function shaped like the DEM modulus
/// (docs/optimizer.md, "Noise-aware selection").
struct Objective {
  std::string name;              ///< one of objective_names()
  bool dem = false;              ///< runs the triaxial test
  bool surrogate = false;        ///< the noisy DEM-like test function
  bool maximise = false;         ///< the quantity is maximised (the fitness told the optimiser is -quantity)
  /// The triaxial test must reach the peak (triaxial.preset "full", 4 % strain): peak strength, dilatancy.
  bool needs_full_protocol = false;
  geometry::GeometricObjective geometric = geometry::GeometricObjective::SumDist;
  std::string quantity;          ///< what is measured, e.g. "youngs_modulus_Pa", "sum_dist_com"
  std::string quantity_label;    ///< for plots, e.g. "Young's modulus (MPa)"
  double display_scale = 1.0;    ///< quantity x scale = the label's unit (1e-6 for MPa)
  std::string display_unit;      ///< " MPa", " kPa", " %" or ""
  /// Typical size of the quantity: the default scale of a two-objective scalarisation, so
  /// that pareto.weight 0.5 trades 1 % of one quantity for 1 % of the other.
  double typical_scale = 1.0;
  /// The quantity comes from the particle's shape alone (geometric objectives), not from a run.
  [[nodiscard]] bool from_shape() const { return !dem && !surrogate; }
};
/// Throws InputError naming `where`, listing objective_names(), for an unknown name.
[[nodiscard]] Objective parse_objective(const std::string& name, const std::string& where = "objective");
[[nodiscard]] std::vector<std::string> objective_names();
/// "stiffest, softest, ..." for error messages.
[[nodiscard]] std::string objective_list();

struct Budget {
  long max_evaluations = 0;      ///< candidates evaluated (each costs `replicates` simulations); 0 = none
  long max_generations = 0;      ///< 0 = none
  double max_core_hours = 0.0;   ///< summed core time of the evaluations; 0 = none
  long max_simulations = 0;      ///< replicate runs (packings) of the search, racing's included; 0 = none
  std::optional<double> target;  ///< stop once the best quantity reaches it (<= when minimising, >= when maximising)
};

/// Adaptive replicates (racing): after `fitness.replicates` packings per candidate, the
/// candidates whose side of the (mu, lambda) selection boundary is uncertain get one more
/// packing each, round after round, until the selection is decided or they reach
/// max_replicates (opt::racing_candidates).
struct RacingSettings {
  bool enabled = false;
  int max_replicates = 4;
  double confidence_z = 1.0;
  /// Per-packing noise (relative standard deviation) assumed until the campaign's own
  /// replicates have measured it (it weighs as 10 degrees of freedom).
  double noise_cv_prior = 0.05;
};

struct FitnessSettings {
  int replicates = 1;                   ///< packings (seeds) per candidate; the mean is the fitness
  bool common_random_numbers = true;    ///< replicate r uses the same seed for every candidate
  /// Fitness told for a failed candidate; unset = ranked last (+inf when minimising).
  std::optional<double> failure_penalty;
  RacingSettings racing;
  /// Objective "surrogate-stiffest": relative noise of one evaluation (the DEM fitness's 4.9 %).
  double surrogate_noise_cv = 0.049;
  /// Objective "surrogate-stiffest": the exponent p of its landscape E_rod + (E_top - E_rod)(1 - r^p);
  /// 3 matches the trimer landscape (flat top), smaller values spread the compact shapes apart.
  double surrogate_exponent = 3.0;
};

/// The final stage: once the search ends, the k most promising shapes (the search
/// distribution's centre and the best-measured distinct candidates) are re-measured on
/// `replicates` fresh packings each; the winner is reported with the probability that it is
/// truly better than the runner-up (opt::rank_final).
struct FinalStageSettings {
  int candidates = 0;          ///< k; 0 = no final stage
  int replicates = 8;          ///< fresh packings per finalist
  bool include_mean = true;    ///< the distribution's centre is a finalist
  /// Candidates closer than this (shape_distance, in sphere diameters) count as one shape.
  double distinct_shape_distance = 0.02;
};

/// Two-objective mode: the fitness told the optimiser is
/// weight * s1 q1 / scale1 + (1 - weight) * s2 q2 / scale2 (s = -1 for a maximised quantity);
/// every evaluated candidate is kept, and report.md draws their Pareto front.
struct ParetoSettings {
  double weight = 0.5;
  std::optional<std::vector<double>> scales;  ///< two positive scales; default: each objective's typical_scale
};

/// Shape moves applied to every candidate before it is evaluated.
struct GeometrySettings {
  /// Close near-contacts with gaps below snap_gap x d (geometry::snap_blueprint), so that
  /// multi-contact shapes have a finite share of blueprint space; 0 = off. The evaluated
  /// blueprint is the snapped one (it rebuilds the snapped cluster); the optimiser is told
  /// its value at the candidate it asked for.
  double snap_gap = 0.0;
};

struct OutputSettings {
  bool shapes = true;          ///< best shape of every generation as VTK and STL
  bool plots = true;           ///< convergence and landscape PNGs (needs /usr/bin/python3 + matplotlib)
  std::string keep_runs = "all";  ///< simulation folders to keep: all, failed, none
};

struct CampaignConfig {
  std::string name = "granevo campaign";
  std::string objective_name = "sum-dist";
  /// Two-objective mode ("objectives": [first, second]): the second objective.
  std::optional<std::string> second_objective_name;
  int n_spheres = 4;
  std::uint64_t seed = 1;
  /// Start of the search (2(n-1) angles); unset = random directions drawn from `seed`.
  std::optional<std::vector<double>> initial_angles;
  nlohmann::json optimizer = nlohmann::json::object();  ///< granevo::opt options (see docs/optimizer.md)
  Budget budget;
  FitnessSettings fitness;
  FinalStageSettings final_stage;
  ParetoSettings pareto;
  GeometrySettings geometry;
  nlohmann::json triaxial = nlohmann::json::object();   ///< granevo::dem protocol (see docs/triaxial.md)
  OutputSettings outputs;

  [[nodiscard]] Objective objective() const { return parse_objective(objective_name); }
  [[nodiscard]] std::optional<Objective> second_objective() const {
    if (!second_objective_name) return std::nullopt;
    return parse_objective(*second_objective_name);
  }
  /// The objectives (one, or two in two-objective mode).
  [[nodiscard]] std::vector<Objective> objectives() const;
  /// Any objective runs the triaxial test.
  [[nodiscard]] bool dem() const;
  /// The scales of the two-objective scalarisation (pareto.scales or the typical ones).
  [[nodiscard]] std::vector<double> pareto_scales() const;
  [[nodiscard]] int dimension() const { return 2 * (n_spheres - 1); }
  [[nodiscard]] nlohmann::json optimizer_options() const;
  /// The initial angles (drawn from the seed unless given).
  [[nodiscard]] std::vector<double> start() const;

  [[nodiscard]] nlohmann::json to_json() const;
  /// Reads and validates a configuration; `where` prefixes key paths ("" for the top level).
  [[nodiscard]] static CampaignConfig from_json(const nlohmann::json& j, const std::string& where = "");
};

}  // namespace granevo::campaign
