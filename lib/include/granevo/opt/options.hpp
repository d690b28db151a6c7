#pragma once
/// Options of granevo's optimisers (CMA-ES and its variants, restarts, noise handling,
/// simulated annealing, random search), validated into messages that name the option, and
/// their JSON form (the `optimizer` section of a configuration; schema in docs/optimizer.md).
///   Options o = Options::from_json(config["optimizer"], "evolve.optimizer");  // validates keys
///   o.validate(x0.size(), "evolve.optimizer");  // e.g. "evolve.optimizer.sigma0: must be > 0, got -1"
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace granevo::opt {

enum class Algorithm {
  Cmaes,               ///< "cmaes"
  SimulatedAnnealing,  ///< "simulated-annealing"
  RandomSearch,        ///< "random-search"
};

enum class Variant {
  Full,    ///< "full": rank-one + rank-mu updates, positive weights (Hansen's tutorial)
  Active,  ///< "active": as full, plus negative weights for the worst half (active CMA)
  RankMu,  ///< "rank-mu": the paper's variant: rank-mu update only (c_1 = 0)
};

enum class RestartStrategy {
  None,   ///< "none": one run
  Ipop,   ///< "ipop": restart with the population multiplied by lambda_factor (Auger & Hansen 2005)
  Bipop,  ///< "bipop": interleave IPOP runs with small-population, small-sigma runs (Hansen 2009)
};

enum class RestartStart {
  X0,       ///< "x0": every run starts its mean at x0
  Uniform,  ///< "uniform": restarts draw the mean uniformly in [lower, upper]
};

struct RestartOptions {
  RestartStrategy strategy = RestartStrategy::None;
  /// Restarts with a larger population allowed (IPOP: every restart; BIPOP: the large regime,
  /// small-population runs are not counted, as in Hansen's codes).
  int max_restarts = 9;
  /// Population growth per large restart: lambda_k = lambda_0 * lambda_factor^k.
  double lambda_factor = 2.0;
  RestartStart start = RestartStart::X0;
};

enum class NoiseTreatment {
  Lambda,  ///< "lambda": on noise lambda *= alpha_lambda, else lambda *= alpha_lambda^(-1/4)
  Sigma,   ///< "sigma": on noise sigma *= alpha_sigma (the paper's first treatment)
};

/// Uncertainty handling (UH-CMA-ES, Hansen, Niederberger, Guzzella & Koumoutsakos 2009):
/// re-evaluations are part of every ask() batch; a rank-change measure s detects noise; while
/// its smoothed value is > 0 the treatment grows the population (default) or the step size.
struct NoiseOptions {
  bool enabled = false;
  NoiseTreatment treatment = NoiseTreatment::Lambda;
  /// Expected re-evaluations per generation = ratio * lambda (randomly rounded); 0 = the
  /// paper's r_lambda = max(0.1, 2 / lambda), i.e. max(0.1 lambda, 2) re-evaluations.
  double reevaluation_ratio = 0.0;
  /// A re-evaluated candidate is perturbed by epsilon * sigma * N(0, C) (0: exact copy).
  double epsilon = 1e-7;
  /// Percentile parameter of the rank-change limit (the paper's theta).
  double theta = 0.2;
  /// Smoothing of the measure: s_bar <- (1 - cs) s_bar + cs s.
  double cs = 0.3;
  /// Step-size factor on noise (treatment sigma); 0 = 1 + 2 / (n + 10).
  double alpha_sigma = 0.0;
  /// Population factor on noise (treatment lambda); 0 = 1 + 2 / (n + 10).
  double alpha_lambda = 0.0;
  /// The noise-grown population stays within [1, max_lambda_factor] times the run's lambda.
  double max_lambda_factor = 20.0;
};

/// Stopping rules. Global rules (budget, generations, target) end the whole optimisation;
/// the local ones (tolfun ... stagnation) end one CMA-ES run, which a restart strategy follows
/// with a new run.
struct StopOptions {
  long max_evaluations = 0;      ///< budget in evaluations across restarts (re-evaluations count); 0 = none
  long max_generations = 0;      ///< ask/tell rounds across restarts; 0 = none
  std::optional<double> target;  ///< stop once the best value is <= target
  double tolfun = 1e-12;         ///< range of recent best values and of this generation's values
  double tolx = 0.0;             ///< all sigma sqrt(C_ii) and sigma p_c,i below; 0 = 1e-12 sigma0
  double tolxup = 1e4;           ///< sigma * max(D) grew by more than this factor (sigma0 far too small)
  double max_condition = 1e14;   ///< condition number of C (see Options::cap_condition)
  bool stagnation = true;        ///< median of recent best and median values no longer improve
  bool no_effect = true;         ///< a 0.1-sigma step along an axis or 0.2-sigma in a coordinate leaves m unchanged
};

/// Simulated annealing: Metropolis acceptance with the geometric cooling
/// T_k = t_start (t_end / t_start)^(k / steps) and an isotropic Gaussian step whose length is
/// adapted every adapt_interval proposals to keep the acceptance rate in [0.4, 0.6] (Corana
/// et al. 1987).
struct AnnealingOptions {
  double t_start = 0.0;  ///< initial temperature; 0 = 0.1 |f(x0)| (1 if f(x0) = 0)
  double t_end = 0.0;    ///< final temperature; 0 = 1e-12 t_start
  long steps = 0;        ///< cooling length in evaluations; 0 = stop.max_evaluations
  int adapt_interval = 20;
};

struct Options {
  Algorithm algorithm = Algorithm::Cmaes;
  Variant variant = Variant::Full;
  std::uint64_t seed = 1;
  /// Initial step size (CMA-ES), initial step (annealing), spread around x0 (random search
  /// without a box), in the user's units.
  double sigma0 = 0.3;
  /// Candidates per generation; 0 = 4 + floor(3 ln n) for CMA-ES, 1 for random search.
  /// Simulated annealing is sequential (0 or 1).
  int lambda = 0;
  /// Optional box (one entry per coordinate, or one entry for all): where restarts start
  /// with restarts.start = uniform, and where random search samples. Not a constraint on CMA-ES.
  std::vector<double> lower, upper;
  RestartOptions restarts;
  NoiseOptions noise;
  StopOptions stop;
  AnnealingOptions annealing;
  /// CMA-ES: instead of ending a run when cond(C) exceeds stop.max_condition, add a multiple
  /// of the identity to C that holds the condition at that value (as Hansen's cmaes.m limits
  /// the condition of C), so sigma keeps shrinking. Landscapes with kinks next to smooth or
  /// flat directions (the blueprint objectives) drive cond(C) up like 1/sigma^2 while still
  /// converging. false: the tutorial's condition-number termination.
  bool cap_condition = true;
  /// CMA-ES: mirrored sampling (Brockhoff, Auger, Hansen, Arnold & Hohm 2010): candidates
  /// come in pairs m + sigma y and m - sigma y (an odd lambda ends with an unpaired one). With a
  /// noisy fitness the pair's two values share the step and differ in its sign, so the mean's
  /// update carries less of the noise (docs/optimizer.md, "Noise-aware selection").
  bool mirrored = false;
  /// Keep one GenerationRecord per generation in the summary (and the saved state).
  bool record_history = true;

  /// Throws InputError naming the first bad option ("optimizer.sigma0: must be > 0, got -1").
  /// dimension < 0 skips the checks that need it (box sizes).
  void validate(int dimension = -1, const std::string& where = "optimizer") const;
  /// Every option, with its value (what from_json reads back).
  [[nodiscard]] nlohmann::json to_json() const;
  /// Reads an options object; absent keys keep their defaults, unknown keys are errors.
  /// "restarts" may be a string ("ipop") or an object, "noise" a bool or an object.
  /// Validates (without the dimension checks).
  [[nodiscard]] static Options from_json(const nlohmann::json& j, const std::string& where = "optimizer");
};

/// CMA-ES default population size 4 + floor(3 ln n).
[[nodiscard]] int default_lambda(int dimension);

[[nodiscard]] std::string to_string(Algorithm a);
[[nodiscard]] std::string to_string(Variant v);
[[nodiscard]] std::string to_string(RestartStrategy s);
[[nodiscard]] std::string to_string(RestartStart s);
[[nodiscard]] std::string to_string(NoiseTreatment t);
/// Parsers; `where` names the option in the error for an unknown name.
[[nodiscard]] Algorithm parse_algorithm(const std::string& name, const std::string& where = "optimizer.algorithm");
[[nodiscard]] Variant parse_variant(const std::string& name, const std::string& where = "optimizer.variant");
[[nodiscard]] RestartStrategy parse_restart_strategy(const std::string& name,
                                                     const std::string& where = "optimizer.restarts.strategy");
[[nodiscard]] RestartStart parse_restart_start(const std::string& name,
                                               const std::string& where = "optimizer.restarts.start");
[[nodiscard]] NoiseTreatment parse_noise_treatment(const std::string& name,
                                                   const std::string& where = "optimizer.noise.treatment");

}  // namespace granevo::opt
