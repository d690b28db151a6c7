// `granevo bench`: the optimiser benchmarks of docs/optimizer.md: standard functions against
// reference medians, the Sloane cluster problems (SI Fig S4), convergence traces (SI Figs S3,
// S5) and the optimiser's own overhead. Each prints JSON with --json; scripts/bench/opt/ runs
// them and plots the figures.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <limits>
#include <sstream>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "granevo/error.hpp"
#include "granevo/geometry/cluster.hpp"
#include "granevo/geometry/descriptors.hpp"
#include "granevo/geometry/objectives.hpp"
#include "granevo/geometry/relax.hpp"
#include "granevo/geometry/shapes.hpp"
#include "granevo/io/cluster_io.hpp"
#include "granevo/io/files.hpp"
#include "granevo/opt/cmaes.hpp"
#include "granevo/opt/optimizer.hpp"
#include "granevo/opt/rng.hpp"
#include "granevo/opt/test_functions.hpp"
#include "granevo/splitmix.hpp"

namespace granevo::driver {
namespace {

using nlohmann::json;

/// Start points come from their own stream: Rng(seed XOR this), the optimiser uses Rng(seed).
/// scripts/bench/opt/pagmo_cmaes.cpp draws the same starts.
constexpr std::uint64_t kStartStream = 0x9E3779B97F4A7C15ULL;

Eigen::VectorXd uniform_unit_start(int n, std::uint64_t seed) {
  opt::Rng r(seed ^ kStartStream);
  Eigen::VectorXd x(n);
  for (int i = 0; i < n; ++i) x[i] = r.uniform();
  return x;
}

/// The blueprint box: theta in [0, pi], phi in [-pi, pi] for every sphere.
std::pair<std::vector<double>, std::vector<double>> blueprint_box(int n_spheres) {
  std::vector<double> lo, hi;
  for (int k = 1; k < n_spheres; ++k) {
    lo.insert(lo.end(), {0.0, -M_PI});
    hi.insert(hi.end(), {M_PI, M_PI});
  }
  return {lo, hi};
}

/// A random blueprint: every angle uniform in the blueprint box.
Eigen::VectorXd random_blueprint_start(int n_spheres, std::uint64_t seed) {
  opt::Rng r(seed ^ kStartStream);
  const auto [lo, hi] = blueprint_box(n_spheres);
  Eigen::VectorXd x(static_cast<Eigen::Index>(lo.size()));
  for (std::size_t i = 0; i < lo.size(); ++i) x[static_cast<Eigen::Index>(i)] = r.uniform(lo[i], hi[i]);
  return x;
}

struct ClusterReference {
  double value = 0;
  std::string source;
};

/// The ground truth of the cluster benchmark: geometry::known_optimum (the paper-notes
/// table; for n >= 8 refined to full precision by long BIPOP searches, docs/optimizer.md,
/// "Cluster ground truth").
ClusterReference cluster_reference(geometry::GeometricObjective objective, int n) {
  const auto known = geometry::known_optimum(objective, n);
  if (!known)
    throw InputError("--n", "must be a sphere count with a known optimum for " + geometry::to_string(objective),
                     std::to_string(n));
  return {*known, n >= 8 ? "paper-notes table, refined by granevo BIPOP searches (geometry::known_optimum)"
                         : "paper-notes table (geometry::known_optimum)"};
}

double error_against(double f, double reference) {
  return reference != 0.0 ? (f - reference) / std::abs(reference) : f - reference;
}

double target_for(double reference, double error) {
  return reference != 0.0 ? reference + error * std::abs(reference) : reference + error;
}

double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto i = static_cast<std::size_t>(std::floor(pos));
  const std::size_t j = std::min(i + 1, v.size() - 1);
  return v[i] + (pos - static_cast<double>(i)) * (v[j] - v[i]);
}

json median_or_null(const std::vector<long>& values) {
  std::vector<double> v;
  for (long x : values)
    if (x >= 0) v.push_back(static_cast<double>(x));
  if (v.empty()) return nullptr;
  return quantile(v, 0.5);
}

json long_or_null(long v) { return v >= 0 ? json(v) : json(nullptr); }

void check_positive(long v, const std::string& name) {
  if (v <= 0) throw InputError(name, "must be > 0", std::to_string(v));
}

void print(const json& j, bool as_json, const std::function<void()>& table) {
  if (as_json)
    std::cout << j.dump(2) << '\n';
  else
    table();
}

// ---------------------------------------------------------------------------------------------
// bench functions

struct FunctionsArgs {
  std::string function = "sphere";
  int dim = 10;
  int seeds = 11;
  std::string variant = "full";
  std::string restarts = "none";
  long max_evals = 1000000;
  int lambda = 0;
  bool json = false;
};

void run_functions(const FunctionsArgs& a) {
  const auto f = opt::test_function(a.function, "--function");
  if (a.dim < 2) throw InputError("--dim", "must be >= 2", std::to_string(a.dim));
  check_positive(a.seeds, "--seeds");
  check_positive(a.max_evals, "--max-evals");
  opt::Options o;
  o.variant = opt::parse_variant(a.variant, "--variant");
  o.restarts.strategy = opt::parse_restart_strategy(a.restarts, "--restarts");
  o.lambda = a.lambda;
  o.sigma0 = 0.3;
  o.stop.target = 1e-10;
  o.stop.max_evaluations = a.max_evals;
  o.record_history = false;
  std::vector<long> evaluations;
  json runs = json::array();
  for (int s = 1; s <= a.seeds; ++s) {
    o.seed = static_cast<std::uint64_t>(s);
    const Eigen::VectorXd x0 = uniform_unit_start(a.dim, o.seed);
    const opt::Summary sum = opt::minimize(f, x0, o.sigma0, o);
    const bool hit = sum.termination == opt::Termination::TargetReached;
    evaluations.push_back(hit ? sum.evaluations : -1);
    runs.push_back({{"seed", s},
                    {"evaluations", long_or_null(evaluations.back())},
                    {"evaluations_used", sum.evaluations},
                    {"best_f", sum.best_f},
                    {"termination", opt::to_string(sum.termination)},
                    {"restarts", sum.restarts},
                    {"x0_first", x0[0]}});
  }
  std::vector<double> hits;
  for (long e : evaluations)
    if (e >= 0) hits.push_back(static_cast<double>(e));
  json ev = json::array();
  for (long e : evaluations) ev.push_back(long_or_null(e));
  const json out = {{"benchmark", "functions"},
                    {"optimizer", "granevo"},
                    {"function", a.function},
                    {"dim", a.dim},
                    {"variant", a.variant},
                    {"restarts", a.restarts},
                    {"seeds", a.seeds},
                    {"sigma0", o.sigma0},
                    {"lambda", a.lambda > 0 ? a.lambda : opt::default_lambda(a.dim)},
                    {"target", 1e-10},
                    {"start", "uniform in [0,1]^N from Rng(seed ^ 0x9E3779B97F4A7C15)"},
                    {"evaluations", ev},
                    {"successes", hits.size()},
                    {"median_evaluations", median_or_null(evaluations)},
                    {"min_evaluations", hits.empty() ? json(nullptr) : json(*std::min_element(hits.begin(), hits.end()))},
                    {"max_evaluations", hits.empty() ? json(nullptr) : json(*std::max_element(hits.begin(), hits.end()))},
                    {"runs", runs}};
  print(out, a.json, [&] {
    std::cout << a.function << " N=" << a.dim << " variant " << a.variant << ": " << hits.size() << "/" << a.seeds
              << " reached 1e-10; median evaluations " << out["median_evaluations"].dump() << " [" << out["min_evaluations"].dump()
              << " - " << out["max_evaluations"].dump() << "]\n";
  });
}

// ---------------------------------------------------------------------------------------------
// Cluster runs (bench clusters, bench trace)

struct ClusterSetup {
  geometry::GeometricObjective objective{};
  int n_spheres = 4;
  ClusterReference reference;
};

struct ClusterRun {
  opt::Summary summary;
  long evaluations_to_loose = -1;   // first generation end with error <= 1e-2
  long evaluations_to_target = -1;  // generation end at which the target was reached
  std::vector<double> best_error;   // after each call (only when asked for)
  // The search's result with the polish included (equal to the optimiser's without it).
  double best_f = std::numeric_limits<double>::infinity();
  Eigen::VectorXd best_x;
  long evaluations = 0;             // optimiser evaluations + polish evaluations
  long polish_evaluations = 0;
  int polishes = 0;
  int polish_improvements = 0;      // polishes that gave a new best
  bool found_by_polish = false;     // the final best came from a polish
  bool target_reached = false;
};

double cluster_value(const ClusterSetup& c, const Eigen::VectorXd& x) {
  return geometry::blueprint_objective(c.objective, geometry::Blueprint::from_angles({x.data(), x.data() + x.size()}));
}

/// The local polish of a run's best blueprint (docs/optimizer.md, "SI Fig S4"): the cluster it
/// builds is relaxed in Cartesian space (spheres roll over each other into contact:
/// geometry::relax_compact), deconstructed back into a blueprint, and that blueprint is
/// evaluated like any candidate. Every objective evaluation the relaxation needs is counted
/// (gradients as 1 + 3n).
struct PolishOutcome {
  Eigen::VectorXd x;
  double f = std::numeric_limits<double>::infinity();
  long evaluations = 0;
};

PolishOutcome polish_blueprint(const ClusterSetup& c, const Eigen::VectorXd& x, std::uint64_t seed, double target,
                               int hops) {
  PolishOutcome out;
  const auto cluster = geometry::build_cluster(geometry::Blueprint::from_angles({x.data(), x.data() + x.size()}), 0.5);
  geometry::PolishOptions po;
  po.seed = seed;
  po.target = target;
  po.hops = hops;
  const geometry::RelaxResult polished = geometry::polish_compact(cluster, c.objective, po);
  out.evaluations = polished.evaluations + 1;
  try {
    const geometry::Deconstruction d = geometry::deconstruct(polished.cluster);
    const auto& angles = d.blueprint.angles();
    out.x = Eigen::Map<const Eigen::VectorXd>(angles.data(), static_cast<Eigen::Index>(angles.size()));
    out.f = cluster_value(c, out.x);
  } catch (const InputError&) {
    // a polished cluster that fell apart or has no blueprint (never seen): no value
  }
  return out;
}

ClusterRun run_cluster(const ClusterSetup& c, const opt::Options& options, std::uint64_t seed, bool trace,
                       const Eigen::VectorXd& start = {}, bool polish = false, int polish_hops = 10) {
  ClusterRun run;
  const auto optimizer =
      opt::make_optimizer(options, start.size() > 0 ? start : random_blueprint_start(c.n_spheres, seed));
  const auto* cmaes = dynamic_cast<const opt::CmaEs*>(optimizer.get());
  polish = polish && cmaes != nullptr;
  const double target = options.stop.target.value_or(-std::numeric_limits<double>::infinity());
  const long budget = options.stop.max_evaluations;
  double best = std::numeric_limits<double>::infinity();
  std::vector<double> values;
  // The best point of the current CMA-ES run, polished when the run ends.
  Eigen::VectorXd run_best_x;
  double run_best_f = std::numeric_limits<double>::infinity();
  int current_run = 0;
  bool first_generation_of_run = true;
  auto consider = [&](const Eigen::VectorXd& x, double f, bool from_polish) {
    if (f < run.best_f) {
      run.best_f = f;
      run.best_x = x;
      run.found_by_polish = from_polish;
    }
  };
  auto do_polish = [&] {
    if (!polish || run_best_x.size() == 0) return;
    const PolishOutcome p = polish_blueprint(c, run_best_x, splitmix64(seed * 7919ULL + static_cast<std::uint64_t>(run.polishes)),
                                             target, polish_hops);
    ++run.polishes;
    run.polish_evaluations += p.evaluations;
    if (p.f < run.best_f) ++run.polish_improvements;
    consider(p.x, p.f, true);
    best = std::min(best, p.f);
    run_best_x.resize(0);
    run_best_f = std::numeric_limits<double>::infinity();
  };
  auto total = [&] { return optimizer->evaluations() + run.polish_evaluations; };
  while (!optimizer->done()) {
    const auto xs = optimizer->ask();
    values.resize(xs.size());
    for (std::size_t i = 0; i < xs.size(); ++i) {
      values[i] = cluster_value(c, xs[i]);
      best = std::min(best, values[i]);
      consider(xs[i], values[i], false);
      if (values[i] < run_best_f) {
        run_best_f = values[i];
        run_best_x = xs[i];
      }
      if (trace) run.best_error.push_back(error_against(best, c.reference.value));
    }
    optimizer->tell(xs, values);
    // The relaxation starts from points CMA-ES sampled: each run's best of its first
    // generation (a fresh region: restarts begin anywhere in the box) and each run's best when
    // it ends (the bottom of the basin it found).
    if (polish && first_generation_of_run && run.best_f > target) {
      first_generation_of_run = false;
      do_polish();
    }
    if (polish && (cmaes->run() != current_run || optimizer->done()) && run.best_f > target) {
      current_run = cmaes->run();
      do_polish();
      first_generation_of_run = true;
    }
    if (run.evaluations_to_loose < 0 && error_against(run.best_f, c.reference.value) <= 1e-2)
      run.evaluations_to_loose = total();
    if (run.best_f <= target) {
      run.target_reached = true;
      break;
    }
    if (budget > 0 && total() >= budget) break;
  }
  run.summary = optimizer->summary();
  run.evaluations = total();
  if (run.summary.termination == opt::Termination::TargetReached) run.target_reached = true;
  if (run.target_reached) run.evaluations_to_target = run.evaluations;
  return run;
}

opt::Options cluster_options(int n_spheres, const std::string& algorithm, const std::string& restarts, double sigma0,
                             int lambda, long budget) {
  opt::Options o;
  if (algorithm == "annealing") {
    o.algorithm = opt::Algorithm::SimulatedAnnealing;
  } else if (algorithm == "random") {
    o.algorithm = opt::Algorithm::RandomSearch;
  } else {
    o.algorithm = opt::Algorithm::Cmaes;
    o.variant = opt::parse_variant(algorithm == "cmaes" ? "full" : algorithm, "--algorithm");
  }
  o.restarts.strategy = opt::parse_restart_strategy(restarts, "--restarts");
  o.restarts.start = opt::RestartStart::Uniform;
  o.restarts.max_restarts = 1000;  // the budget ends the search, not a restart count
  std::tie(o.lower, o.upper) = blueprint_box(n_spheres);
  o.sigma0 = sigma0;
  o.lambda = lambda;
  o.stop.max_evaluations = budget;
  o.record_history = false;
  return o;
}

ClusterSetup cluster_setup(const std::string& objective, int n) {
  ClusterSetup c;
  c.objective = geometry::parse_geometric_objective(objective);
  if (n < 3) throw InputError("--n", "must be >= 3", std::to_string(n));
  c.n_spheres = n;
  c.reference = cluster_reference(c.objective, n);
  return c;
}

// ---------------------------------------------------------------------------------------------
// bench clusters

struct ClustersArgs {
  std::string objective = "sum-dist";
  int n = 4;
  int seeds = 20;
  std::string restarts = "none";
  long budget = 1000000;
  std::string variant = "full";
  double sigma0 = 1.0;
  int lambda = 0;
  double target_error = 1e-10;
  double lambda_factor = 2.0;
  std::string start_angles;
  std::string polish = "relax";
  int polish_hops = 10;
  bool json = false;
};

void run_clusters(const ClustersArgs& a) {
  const ClusterSetup c = cluster_setup(a.objective, a.n);
  check_positive(a.seeds, "--seeds");
  check_positive(a.budget, "--budget");
  if (!(a.target_error >= 0.0)) throw InputError("--target-error", "must be >= 0", to_message(a.target_error));
  opt::Options o = cluster_options(a.n, a.variant, a.restarts, a.sigma0, a.lambda, a.budget);
  if (!(a.lambda_factor >= 1.0)) throw InputError("--lambda-factor", "must be >= 1", to_message(a.lambda_factor));
  o.restarts.lambda_factor = a.lambda_factor;
  if (a.target_error > 0) o.stop.target = target_for(c.reference.value, a.target_error);
  Eigen::VectorXd start;
  if (!a.start_angles.empty()) {
    const std::vector<double> v = io::parse_number_list(a.start_angles, "--start-angles");
    if (static_cast<int>(v.size()) != 2 * (a.n - 1))
      throw InputError("--start-angles", "must hold 2(n-1) = " + std::to_string(2 * (a.n - 1)) + " angles",
                       std::to_string(v.size()));
    start = Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
  }
  if (a.polish != "none" && a.polish != "relax")
    throw InputError("--polish", "must be relax or none", "'" + a.polish + "'");
  if (a.polish_hops < 0) throw InputError("--polish-hops", "must be >= 0", std::to_string(a.polish_hops));
  const bool polish = a.polish == "relax";
  std::vector<long> to_target, to_loose;
  double best_value = std::numeric_limits<double>::infinity();
  Eigen::VectorXd best_angles;
  json runs = json::array();
  int successes = 0, by_polish = 0;
  long polish_evaluations = 0, all_evaluations = 0;
  for (int s = 1; s <= a.seeds; ++s) {
    o.seed = static_cast<std::uint64_t>(s);
    const ClusterRun r = run_cluster(c, o, o.seed, false, start, polish, a.polish_hops);
    const double err = error_against(r.best_f, c.reference.value);
    const bool success = err <= a.target_error;
    successes += success ? 1 : 0;
    by_polish += success && r.found_by_polish ? 1 : 0;
    to_target.push_back(success ? r.evaluations : -1);
    to_loose.push_back(r.evaluations_to_loose);
    polish_evaluations += r.polish_evaluations;
    all_evaluations += r.evaluations;
    if (r.best_f < best_value) {
      best_value = r.best_f;
      best_angles = r.best_x;
    }
    runs.push_back({{"seed", s},
                    {"success", success},
                    {"best_f", r.best_f},
                    {"error", err},
                    {"evaluations", r.evaluations},
                    {"evaluations_to_1e-2", long_or_null(r.evaluations_to_loose)},
                    {"evaluations_to_target", long_or_null(success ? r.evaluations : -1)},
                    {"restarts", r.summary.restarts},
                    {"polishes", r.polishes},
                    {"polish_evaluations", r.polish_evaluations},
                    {"polish_improvements", r.polish_improvements},
                    {"found_by_polish", r.found_by_polish},
                    {"termination", opt::to_string(r.summary.termination)}});
  }
  std::ostringstream best_text;
  best_text << std::setprecision(15) << best_value;
  const json out = {{"benchmark", "clusters"},
                    {"objective", a.objective},
                    {"n", a.n},
                    {"dimension", 2 * (a.n - 1)},
                    {"seeds", a.seeds},
                    {"restarts", a.restarts},
                    {"lambda_factor", a.lambda_factor},
                    {"variant", a.variant},
                    {"budget", a.budget},
                    {"sigma0", a.sigma0},
                    {"lambda", a.lambda > 0 ? a.lambda : opt::default_lambda(2 * (a.n - 1))},
                    {"start", a.start_angles.empty() ? "every angle uniform: theta in [0, pi], phi in [-pi, pi] (restarts too)"
                                                     : "--start-angles (restarts uniform)"},
                    {"polish", a.polish},
                    {"polish_hops", a.polish_hops},
                    {"target_error", a.target_error},
                    {"reference", c.reference.value},
                    {"reference_source", c.reference.source},
                    {"success_probability", static_cast<double>(successes) / a.seeds},
                    {"median_evaluations", median_or_null(to_target)},
                    {"median_evaluations_to_1e-2", median_or_null(to_loose)},
                    {"successes_found_by_polish", by_polish},
                    {"polish_share_of_evaluations",
                     all_evaluations > 0 ? static_cast<double>(polish_evaluations) / static_cast<double>(all_evaluations) : 0.0},
                    {"best_value", best_value},
                    {"best_value_text", best_text.str()},
                    {"best_error", error_against(best_value, c.reference.value)},
                    {"best_angles", std::vector<double>(best_angles.data(), best_angles.data() + best_angles.size())},
                    {"runs", runs}};
  print(out, a.json, [&] {
    std::cout << a.objective << " n=" << a.n << " restarts " << a.restarts << ", polish " << a.polish << ": success "
              << successes << "/" << a.seeds
              << ", median evaluations to target " << out["median_evaluations"].dump() << ", to 1e-2 "
              << out["median_evaluations_to_1e-2"].dump() << ", best value " << best_text.str() << " (reference "
              << std::setprecision(12) << c.reference.value << ")\n";
  });
}

// ---------------------------------------------------------------------------------------------
// bench relax: the polish alone, from random blueprints (no CMA-ES): how often one polished
// start lands on the known optimum, and what it costs (the baseline the polished BIPOP is
// compared with in docs/optimizer.md).

struct RelaxArgs {
  std::string objective = "sum-dist";
  int n = 9;
  int starts = 100;
  int hops = 10;
  bool json = false;
};

void run_relax(const RelaxArgs& a) {
  const ClusterSetup c = cluster_setup(a.objective, a.n);
  check_positive(a.starts, "--starts");
  if (a.hops < 0) throw InputError("--hops", "must be >= 0", std::to_string(a.hops));
  int hits = 0;
  long evaluations = 0;
  json starts = json::array();
  for (int s = 1; s <= a.starts; ++s) {
    const Eigen::VectorXd x = random_blueprint_start(a.n, static_cast<std::uint64_t>(s));
    const PolishOutcome p =
        polish_blueprint(c, x, splitmix64(static_cast<std::uint64_t>(s)), target_for(c.reference.value, 1e-10), a.hops);
    const double err = error_against(p.f, c.reference.value);
    hits += err <= 1e-10 ? 1 : 0;
    evaluations += p.evaluations;
    starts.push_back({{"start", s}, {"error", err}, {"evaluations", p.evaluations}});
  }
  const double rate = static_cast<double>(hits) / a.starts;
  const json out = {{"benchmark", "relax"},
                    {"objective", a.objective},
                    {"n", a.n},
                    {"starts", a.starts},
                    {"hops", a.hops},
                    {"success_per_start", rate},
                    {"evaluations_per_start", static_cast<double>(evaluations) / a.starts},
                    {"runs", starts}};
  print(out, a.json, [&] {
    std::cout << a.objective << " n=" << a.n << ": " << hits << "/" << a.starts << " polished random starts reach the optimum, "
              << evaluations / a.starts << " evaluations per start\n";
  });
}

// ---------------------------------------------------------------------------------------------
// bench rule: the paper's rule for the stiffest n-cluster, the most compact (n+1)-cluster minus
// one sphere, every distinct removal, as blueprints (for the campaign table).

struct RuleArgs {
  int n = 4;
  std::string objective = "second-moment";
  int seeds = 4;
  bool json = false;
};

void run_rule(const RuleArgs& a) {
  if (a.n < 2 || a.n > 11) throw InputError("--n", "must be in [2, 11] (the (n+1)-cluster needs a known optimum)", std::to_string(a.n));
  check_positive(a.seeds, "--seeds");
  const ClusterSetup c = cluster_setup(a.objective, a.n + 1);
  // The most compact (n+1)-cluster: the polished BIPOP search of `bench clusters`, best of a
  // few seeds, checked against the known optimum.
  opt::Options o = cluster_options(a.n + 1, "full", "bipop", 1.0, 0, 1000000);
  o.stop.target = target_for(c.reference.value, 1e-10);
  double best = std::numeric_limits<double>::infinity();
  Eigen::VectorXd best_x;
  for (int s = 1; s <= a.seeds; ++s) {
    o.seed = static_cast<std::uint64_t>(s);
    const ClusterRun r = run_cluster(c, o, o.seed, false, {}, true);
    if (r.best_f < best) {
      best = r.best_f;
      best_x = r.best_x;
    }
  }
  const double err = error_against(best, c.reference.value);
  if (err > 1e-10)
    throw std::runtime_error("bench rule: the search did not reach the known optimum of " + a.objective + " n = " +
                             std::to_string(a.n + 1) + " (relative error " + to_message(err) + ")");
  const auto compact =
      geometry::build_cluster(geometry::Blueprint::from_angles({best_x.data(), best_x.data() + best_x.size()}), 0.5);
  json shapes = json::array();
  for (const auto& removal : geometry::distinct_removals(compact)) {
    const geometry::Deconstruction d = geometry::deconstruct(removal.cluster);
    const auto rebuilt = geometry::build_cluster(d.blueprint, 0.5);
    json entry = io::descriptors_to_json(geometry::describe(rebuilt));
    entry["angles"] = d.blueprint.angles();
    entry["exact"] = d.exact;
    entry["removed"] = removal.removed;
    entry["equivalent_removals"] = removal.removed.size();
    entry["centers"] = io::cluster_to_json(rebuilt)["centers"];
    shapes.push_back(entry);
  }
  const json out = {{"benchmark", "rule"},
                    {"n", a.n},
                    {"objective", a.objective},
                    {"compact_cluster_n", a.n + 1},
                    {"compact_value", best},
                    {"compact_reference", c.reference.value},
                    {"compact_angles", std::vector<double>(best_x.data(), best_x.data() + best_x.size())},
                    {"compact_contacts", geometry::contact_pairs(compact).size()},
                    {"shapes", shapes}};
  print(out, a.json, [&] {
    std::cout << "most compact " << a.n + 1 << "-cluster (" << a.objective << " " << std::setprecision(12) << best
              << ", " << geometry::contact_pairs(compact).size() << " contacts) minus one sphere: " << shapes.size()
              << " distinct shape(s)\n";
    for (const auto& sh : shapes)
      std::cout << "  " << sh["contacts"] << " contacts, aspect ratio " << sh["aspect_ratio"] << ", removing any of "
                << sh["removed"].dump() << ": --angles=" << [&] {
                     std::string t;
                     for (const auto& v : sh["angles"]) t += (t.empty() ? "" : ",") + to_message(v.get<double>());
                     return t;
                   }() << "\n";
  });
}

// ---------------------------------------------------------------------------------------------
// bench trace

struct TraceArgs {
  std::string objective = "sum-dist";
  int n = 4;
  std::string algorithm = "cmaes";
  std::string restarts = "none";
  int seeds = 20;
  long budget = 3000;
  double sigma0 = 1.0;
  int lambda = 0;
  int points = 300;
  std::string export_dir;
  bool json = false;
};

void export_shape(const ClusterSetup& c, const Eigen::VectorXd& angles, const std::filesystem::path& stem) {
  const geometry::Cluster cluster =
      geometry::canonical_pose(geometry::build_cluster(geometry::Blueprint::from_angles({angles.data(), angles.data() + angles.size()}), 0.5));
  io::write_file(stem.string() + ".vtk", [&](std::ostream& out) { io::write_vtk(cluster, out, "granevo bench trace best shape"); });
  io::write_file(stem.string() + ".stl", [&](std::ostream& out) { io::write_stl(cluster, out, 5.0, 1); });
  json j = io::descriptors_to_json(geometry::describe(cluster));
  j["angles"] = std::vector<double>(angles.data(), angles.data() + angles.size());
  j["objective"] = geometry::to_string(c.objective);
  j["value"] = cluster_value(c, angles);
  j["centers"] = io::cluster_to_json(cluster)["centers"];
  io::write_json(stem.string() + ".json", j);
}

void run_trace(const TraceArgs& a) {
  const ClusterSetup c = cluster_setup(a.objective, a.n);
  check_positive(a.seeds, "--seeds");
  check_positive(a.budget, "--budget");
  check_positive(a.points, "--points");
  const std::vector<std::string> algorithms = {"cmaes", "active", "rank-mu", "annealing", "random"};
  if (std::find(algorithms.begin(), algorithms.end(), a.algorithm) == algorithms.end())
    throw InputError("--algorithm", "must be one of cmaes, active, rank-mu, annealing, random", "'" + a.algorithm + "'");
  opt::Options o = cluster_options(a.n, a.algorithm, a.restarts, a.sigma0, a.lambda, a.budget);
  std::vector<long> calls;
  for (int k = 1; k <= a.points; ++k) {
    const long call = std::max(1L, static_cast<long>(std::llround(static_cast<double>(a.budget) * k / a.points)));
    if (calls.empty() || call > calls.back()) calls.push_back(call);
  }
  std::vector<std::vector<double>> per_seed;
  json finals = json::array();
  double best_error = std::numeric_limits<double>::infinity();
  Eigen::VectorXd best_angles;
  int best_seed = 0;
  for (int s = 1; s <= a.seeds; ++s) {
    o.seed = static_cast<std::uint64_t>(s);
    const ClusterRun r = run_cluster(c, o, o.seed, true);
    std::vector<double> at;
    for (long call : calls) {
      const auto i = static_cast<std::size_t>(std::min<long>(call, static_cast<long>(r.best_error.size())) - 1);
      at.push_back(r.best_error[i]);
    }
    per_seed.push_back(at);
    finals.push_back({{"seed", s},
                      {"best_f", r.summary.best_f},
                      {"error", error_against(r.summary.best_f, c.reference.value)},
                      {"evaluations", r.summary.evaluations},
                      {"generations", r.summary.generations},
                      {"termination", opt::to_string(r.summary.termination)},
                      {"best_angles", std::vector<double>(r.summary.best_x.data(), r.summary.best_x.data() + r.summary.best_x.size())}});
    if (error_against(r.summary.best_f, c.reference.value) < best_error) {
      best_error = error_against(r.summary.best_f, c.reference.value);
      best_angles = r.summary.best_x;
      best_seed = s;
    }
  }
  if (!a.export_dir.empty())
    export_shape(c, best_angles,
                 std::filesystem::path(a.export_dir) / (a.objective + "_n" + std::to_string(a.n) + "_" + a.algorithm + "_best"));
  json median = json::array(), q25 = json::array(), q75 = json::array();
  for (std::size_t k = 0; k < calls.size(); ++k) {
    std::vector<double> v;
    for (const auto& row : per_seed) v.push_back(row[k]);
    median.push_back(quantile(v, 0.5));
    q25.push_back(quantile(v, 0.25));
    q75.push_back(quantile(v, 0.75));
  }
  const json out = {{"benchmark", "trace"},
                    {"objective", a.objective},
                    {"n", a.n},
                    {"dimension", 2 * (a.n - 1)},
                    {"algorithm", a.algorithm},
                    {"restarts", a.restarts},
                    {"seeds", a.seeds},
                    {"budget", a.budget},
                    {"sigma0", a.sigma0},
                    {"lambda", o.algorithm == opt::Algorithm::Cmaes
                                   ? (a.lambda > 0 ? a.lambda : opt::default_lambda(2 * (a.n - 1)))
                                   : std::max(1, a.lambda)},
                    {"reference", c.reference.value},
                    {"error", c.reference.value != 0.0 ? "relative: (f - f*) / |f*|" : "absolute: f - f*"},
                    {"calls", calls},
                    {"median", median},
                    {"q25", q25},
                    {"q75", q75},
                    {"per_seed", per_seed},
                    {"best_seed", best_seed},
                    {"final", finals}};
  print(out, a.json, [&] {
    std::cout << a.algorithm << " on " << a.objective << " n=" << a.n << ": median error after " << calls.back()
              << " calls " << median.back().dump() << " [q25 " << q25.back().dump() << ", q75 " << q75.back().dump() << "]\n";
  });
}

// ---------------------------------------------------------------------------------------------
// bench noise

struct NoiseArgs {
  std::string noise = "additive";
  double level = 1.0;
  int dim = 10;
  long budget = 20000;
  int seeds = 11;
  std::string treatment = "lambda";
  bool json = false;
};

void run_noise(const NoiseArgs& a) {
  if (a.noise != "additive" && a.noise != "multiplicative")
    throw InputError("--noise", "must be additive or multiplicative", "'" + a.noise + "'");
  if (a.treatment != "none" && a.treatment != "lambda" && a.treatment != "sigma")
    throw InputError("--treatment", "must be none, lambda or sigma", "'" + a.treatment + "'");
  if (!(a.level >= 0.0)) throw InputError("--level", "must be >= 0", to_message(a.level));
  check_positive(a.dim, "--dim");
  check_positive(a.budget, "--budget");
  check_positive(a.seeds, "--seeds");
  std::vector<double> finals;
  json runs = json::array();
  for (int s = 1; s <= a.seeds; ++s) {
    opt::Options o;
    o.seed = static_cast<std::uint64_t>(s);
    o.noise.enabled = a.treatment != "none";
    if (o.noise.enabled) o.noise.treatment = opt::parse_noise_treatment(a.treatment, "--treatment");
    o.stop.max_evaluations = a.budget;
    o.stop.tolfun = 0;  // the noise keeps values apart: spend the whole budget
    o.stop.stagnation = false;
    opt::Rng noise(1000 + static_cast<std::uint64_t>(s));
    const bool additive = a.noise == "additive";
    const auto f = [&](const Eigen::VectorXd& x) {
      const double v = x.squaredNorm();
      return additive ? v + a.level * noise.normal() : v * (1.0 + a.level * noise.normal());
    };
    const opt::Summary sum = opt::minimize(f, Eigen::VectorXd::Ones(a.dim), 0.5, o);
    finals.push_back(sum.mean.squaredNorm());
    runs.push_back({{"seed", s},
                    {"true_f_of_mean", finals.back()},
                    {"evaluations", sum.evaluations},
                    {"final_lambda", sum.history.empty() ? 0 : sum.history.back().lambda},
                    {"final_sigma", sum.sigma},
                    {"termination", opt::to_string(sum.termination)}});
  }
  const json out = {{"benchmark", "noise"},
                    {"function", std::string("sphere ") + (a.noise == "additive" ? "+ level N(0,1)" : "* (1 + level N(0,1))")},
                    {"noise", a.noise},
                    {"level", a.level},
                    {"dim", a.dim},
                    {"budget", a.budget},
                    {"seeds", a.seeds},
                    {"treatment", a.treatment},
                    {"start", "x0 = ones, sigma0 = 0.5"},
                    {"median_true_f_of_mean", quantile(finals, 0.5)},
                    {"runs", runs}};
  print(out, a.json, [&] {
    std::cout << a.noise << " noise " << a.level << ", treatment " << a.treatment << ": median true f(mean) "
              << quantile(finals, 0.5) << " after " << a.budget << " evaluations\n";
  });
}

// ---------------------------------------------------------------------------------------------
// bench overhead

struct OverheadArgs {
  int dim = 38;
  int lambda = 14;
  long generations = 20000;
  std::string variant = "full";
  bool json = false;
};

void run_overhead(const OverheadArgs& a) {
  check_positive(a.dim, "--dim");
  check_positive(a.generations, "--generations");
  if (a.lambda < 2) throw InputError("--lambda", "must be >= 2", std::to_string(a.lambda));
  opt::Options o;
  o.variant = opt::parse_variant(a.variant, "--variant");
  o.lambda = a.lambda;
  o.stop.max_generations = a.generations + 1;  // never the reason to stop inside the timed loop
  o.stop.tolfun = 0;
  o.stop.stagnation = false;
  o.stop.no_effect = false;
  o.stop.tolxup = 1e300;
  o.stop.max_condition = 1e300;
  o.record_history = false;
  opt::CmaEs es(o, Eigen::VectorXd::Zero(a.dim));
  // Random values: the ranking is arbitrary, so the distribution neither converges nor
  // degenerates and every generation costs the same.
  opt::Rng values_rng(99);
  std::vector<double> values(static_cast<std::size_t>(a.lambda));
  // Timed in blocks: on a shared machine the fastest block is the least disturbed estimate of
  // the cost; the median block shows the typical one.
  using clock = std::chrono::steady_clock;
  const long block = std::max(1L, std::min(500L, a.generations / 10));
  std::vector<double> per_block, ask_block, tell_block;
  clock::duration in_ask{}, in_tell{};
  long in_block = 0;
  for (long g = 0; g < a.generations; ++g) {
    for (double& v : values) v = values_rng.uniform();
    const auto t0 = clock::now();
    const auto xs = es.ask();
    const auto t1 = clock::now();
    es.tell(xs, values);
    const auto t2 = clock::now();
    in_ask += t1 - t0;
    in_tell += t2 - t1;
    if (++in_block == block) {
      const auto us = [&](clock::duration d) { return std::chrono::duration<double, std::micro>(d).count() / block; };
      per_block.push_back(us(in_ask + in_tell));
      ask_block.push_back(us(in_ask));
      tell_block.push_back(us(in_tell));
      in_ask = in_tell = clock::duration{};
      in_block = 0;
    }
  }
  const std::size_t best = static_cast<std::size_t>(std::min_element(per_block.begin(), per_block.end()) - per_block.begin());
  const double total = per_block[best];
  const json out = {{"benchmark", "overhead"},
                    {"dim", a.dim},
                    {"lambda", a.lambda},
                    {"variant", a.variant},
                    {"generations", a.generations},
                    {"blocks", per_block.size()},
                    {"eigen_interval_generations", es.parameters().eigen_interval},
                    {"us_per_ask_tell", total},
                    {"us_per_ask_tell_median", quantile(per_block, 0.5)},
                    {"us_per_ask", ask_block[best]},
                    {"us_per_tell", tell_block[best]},
                    {"us_per_candidate", total / a.lambda}};
  print(out, a.json, [&] {
    std::cout << std::setprecision(4) << "dim " << a.dim << ", lambda " << a.lambda << " (" << a.variant
              << "): " << total << " us per ask+tell in the fastest block (ask " << ask_block[best] << ", tell "
              << tell_block[best] << "), median block " << quantile(per_block, 0.5) << "; " << total / a.lambda
              << " us per candidate\n";
  });
}

}  // namespace

void add_bench_command(CLI::App& app) {
  CLI::App* bench = app.add_subcommand("bench", "Optimiser benchmarks (docs/optimizer.md); JSON with --json");
  bench->require_subcommand(1);

  auto fa = std::make_shared<FunctionsArgs>();
  CLI::App* fn = bench->add_subcommand(
      "functions", "Evaluations to f <= 1e-10 on a standard function (start uniform in [0,1]^N, sigma0 0.3)");
  fn->add_option("--function", fa->function, "sphere, ellipsoid (condition 1e6) or rosenbrock")->required();
  fn->add_option("--dim", fa->dim, "Dimension N")->required();
  fn->add_option("--seeds", fa->seeds, "Seeds 1..S (default 11)");
  fn->add_option("--variant", fa->variant, "full, active or rank-mu (default full)");
  fn->add_option("--restarts", fa->restarts, "none, ipop or bipop (default none)");
  fn->add_option("--max-evals", fa->max_evals, "Budget per seed (default 1000000)");
  fn->add_option("--lambda", fa->lambda, "Population size (default 4 + floor(3 ln N))");
  fn->add_flag("--json", fa->json, "Print JSON: evaluations (null where not reached), median_evaluations, runs");
  fn->callback([fa] { run_functions(*fa); });

  auto ca = std::make_shared<ClustersArgs>();
  CLI::App* cl = bench->add_subcommand(
      "clusters", "Success probability on the Sloane cluster problems (SI Fig S4) from random blueprints");
  cl->add_option("--objective", ca->objective, "sum-dist or second-moment (any objective with a known optimum)")->required();
  cl->add_option("--n", ca->n, "Number of spheres (dimension 2(n-1))")->required();
  cl->add_option("--seeds", ca->seeds, "Seeds 1..S (default 20)");
  cl->add_option("--restarts", ca->restarts, "none, ipop or bipop (default none)");
  cl->add_option("--budget", ca->budget, "Evaluations per seed, restarts included (default 1000000)");
  cl->add_option("--variant", ca->variant, "full, active or rank-mu (default full)");
  cl->add_option("--sigma0", ca->sigma0, "Initial step size in rad (default 1)");
  cl->add_option("--lambda", ca->lambda, "Initial population size (default 4 + floor(3 ln 2(n-1)))");
  cl->add_option("--lambda-factor", ca->lambda_factor,
                 "Population growth per restart (default 2; 1 = independent restarts at the default lambda)");
  cl->add_option("--target-error", ca->target_error,
                 "Success: relative error <= this (default 1e-10); 0 runs the whole budget (reference refinement)");
  cl->add_option("--start-angles", ca->start_angles,
                 "Start every seed from this blueprint (theta1,phi1,...) instead of a random one (polishing)");
  cl->add_option("--polish", ca->polish,
                 "relax (default): polish each CMA-ES run's first-generation best and final best in Cartesian space "
                 "(relax into contact, basin hopping), deconstructed back into a blueprint (its evaluations count); "
                 "none: CMA-ES alone");
  cl->add_option("--polish-hops", ca->polish_hops, "Basin-hopping moves per polish (default 10; 0: the two descents only)");
  cl->add_flag("--json", ca->json, "Print JSON: success_probability, median_evaluations, best_value, runs");
  cl->callback([ca] { run_clusters(*ca); });

  auto xa = std::make_shared<RelaxArgs>();
  CLI::App* rx = bench->add_subcommand(
      "relax", "The clusters benchmark's polish alone, from random blueprints: success per start and its cost");
  rx->add_option("--objective", xa->objective, "sum-dist or second-moment")->required();
  rx->add_option("--n", xa->n, "Number of spheres")->required();
  rx->add_option("--starts", xa->starts, "Random blueprints (default 100)");
  rx->add_option("--hops", xa->hops, "Basin-hopping moves per polish (default 10)");
  rx->add_flag("--json", xa->json, "Print JSON");
  rx->callback([xa] { run_relax(*xa); });

  auto ra = std::make_shared<RuleArgs>();
  CLI::App* ru = bench->add_subcommand(
      "rule", "The paper's rule for the stiffest n-cluster: the most compact (n+1)-cluster minus one sphere, every "
              "distinct removal, as blueprints");
  ru->add_option("--n", ra->n, "Spheres of the particle (the compact cluster has n + 1)")->required();
  ru->add_option("--objective", ra->objective, "Compactness: second-moment (default) or sum-dist");
  ru->add_option("--seeds", ra->seeds, "Searches for the compact cluster (default 4)");
  ru->add_flag("--json", ra->json, "Print JSON: the compact cluster and each distinct shape's angles and descriptors");
  ru->callback([ra] { run_rule(*ra); });

  auto ta = std::make_shared<TraceArgs>();
  CLI::App* tr = bench->add_subcommand(
      "trace", "Best error vs function calls on a cluster problem (SI Figs S3, S5), median and quartiles over seeds");
  tr->add_option("--objective", ta->objective, "sum-dist, second-moment, max-sum-dist (even n) or ring")->required();
  tr->add_option("--n", ta->n, "Number of spheres")->required();
  tr->add_option("--algorithm", ta->algorithm, "cmaes (full), active, rank-mu, annealing or random (default cmaes)");
  tr->add_option("--restarts", ta->restarts, "none, ipop or bipop for CMA-ES (default none)");
  tr->add_option("--seeds", ta->seeds, "Seeds 1..S (default 20)");
  tr->add_option("--budget", ta->budget, "Function calls per seed (default 3000)");
  tr->add_option("--sigma0", ta->sigma0, "Initial step size in rad (default 1)");
  tr->add_option("--lambda", ta->lambda, "Population (CMA-ES) or batch size (random search)");
  tr->add_option("--points", ta->points, "Checkpoints on the calls axis (default 300)");
  tr->add_option("--export-dir", ta->export_dir,
                 "Write the best seed's final shape as VTK, STL (mm, 5 mm spheres) and JSON here");
  tr->add_flag("--json", ta->json, "Print JSON: calls, median, q25, q75, per_seed, final");
  tr->callback([ta] { run_trace(*ta); });

  auto na = std::make_shared<NoiseArgs>();
  CLI::App* nz = bench->add_subcommand(
      "noise", "Noisy sphere: true f at the final mean, plain CMA-ES vs uncertainty handling (equal budget)");
  nz->add_option("--noise", na->noise, "additive (f + level N) or multiplicative (f (1 + level N)); default additive");
  nz->add_option("--level", na->level, "Noise level (default 1)");
  nz->add_option("--dim", na->dim, "Dimension (default 10)");
  nz->add_option("--budget", na->budget, "Evaluations per seed, re-evaluations included (default 20000)");
  nz->add_option("--seeds", na->seeds, "Seeds 1..S (default 11)");
  nz->add_option("--treatment", na->treatment, "none (plain CMA-ES), lambda or sigma (default lambda)");
  nz->add_flag("--json", na->json, "Print JSON");
  nz->callback([na] { run_noise(*na); });

  auto oa = std::make_shared<OverheadArgs>();
  CLI::App* ov = bench->add_subcommand("overhead", "Microseconds per CMA-ES ask+tell, evaluations excluded");
  ov->add_option("--dim", oa->dim, "Dimension (default 38: a 20-sphere blueprint)");
  ov->add_option("--lambda", oa->lambda, "Population size (default 14 = 4 + floor(3 ln 38))");
  ov->add_option("--generations", oa->generations, "Timed generations (default 20000)");
  ov->add_option("--variant", oa->variant, "full, active or rank-mu (default full)");
  ov->add_flag("--json", oa->json, "Print JSON");
  ov->callback([oa] { run_overhead(*oa); });
}

}  // namespace granevo::driver
