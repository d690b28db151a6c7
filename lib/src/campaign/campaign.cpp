#include "granevo/campaign/campaign.hpp"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <sstream>

#include "granevo/campaign/ledger.hpp"
#include "granevo/error.hpp"
#include "granevo/geometry/cluster.hpp"
#include "granevo/geometry/descriptors.hpp"
#include "granevo/geometry/objectives.hpp"
#include "granevo/geometry/relax.hpp"
#include "granevo/io/cluster_io.hpp"
#include "granevo/io/files.hpp"
#include "granevo/opt/optimizer.hpp"
#include "granevo/seeds.hpp"
#include "granevo/opt/selection.hpp"

namespace granevo::campaign {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr int kCheckpointFormat = 1;

std::string candidate_id(long generation, int candidate) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "g%04ld-c%02d", generation, candidate);
  return buffer;
}

std::string replicate_id(long generation, int candidate, int replicate) {
  return candidate_id(generation, candidate) + "-r" + std::to_string(replicate);
}

std::uint64_t replicate_seed(const CampaignConfig& c, long generation, int candidate, int replicate) {
  return seeds::campaign_replicate(c.seed, generation, candidate, replicate, c.fitness.common_random_numbers);
}

/// Seeds of the final stage: fresh packings, never used by the search (their own stream).
std::uint64_t final_seed(const CampaignConfig& c, int replicate) {
  return seeds::campaign_final(c.seed, replicate);
}

std::string final_id(int finalist, int replicate) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "final-c%02d-r%d", finalist, replicate);
  return buffer;
}

double sphere_radius_for(const CampaignConfig& c) {
  if (!c.dem()) return 0.5;
  return c.triaxial.contains("particles") && c.triaxial["particles"].contains("sphere_radius_m")
             ? c.triaxial["particles"]["sphere_radius_m"].get<double>()
             : 2.5e-3;
}

/// The blueprint actually evaluated for a candidate: the candidate itself, or with
/// geometry.snap_gap its snapped blueprint (which rebuilds the snapped cluster).
std::vector<double> evaluated_angles(const CampaignConfig& c, const std::vector<double>& x) {
  if (c.geometry.snap_gap <= 0.0) return x;
  const auto snapped = geometry::snap_blueprint(geometry::Blueprint::from_angles(x), 0.5, c.geometry.snap_gap);
  return snapped.blueprint.angles();
}

/// Every DEM quantity the triaxial test reports in a replicate's details.
const std::vector<std::string>& dem_quantities() {
  static const std::vector<std::string> q = {"youngs_modulus_Pa", "peak_deviator_Pa", "packing_fraction",
                                             "volumetric_strain_at_peak"};
  return q;
}

/// An objective's quantity in one finished replicate (nullopt if it did not give one). Shape
/// quantities are the same for every replicate and come from `shape_value`.
std::optional<double> replicate_quantity(const Objective& o, const json& rep, double shape_value, bool alone = false) {
  if (rep["status"] != "ok") return std::nullopt;
  // A shape quantity next to a measured one (two objectives): computed from the blueprint, as
  // the geometric fitness would. Alone, the objective is the value the fitness returned (a
  // user's fitness through the library may compute anything).
  if (o.from_shape() && !(alone && rep["value"].is_number())) return shape_value;
  if (o.from_shape()) return rep["value"].get<double>();
  if (o.surrogate || o.quantity == "youngs_modulus_Pa") return rep["value"].get<double>();
  const json& d = rep.value("details", json::object());
  if (d.contains(o.quantity) && d[o.quantity].is_number() && std::isfinite(d[o.quantity].get<double>()))
    return d[o.quantity].get<double>();
  return std::nullopt;
}

/// A replicate's value as the optimiser minimises it, before the periodic bound: the signed
/// quantity, or in two-objective mode the weighted sum of the scaled signed quantities.
std::optional<double> replicate_fitness(const CampaignConfig& config, const std::vector<Objective>& objectives,
                                        const json& rep, const std::vector<double>& shape_values) {
  std::vector<double> q;
  for (std::size_t k = 0; k < objectives.size(); ++k) {
    const auto v = replicate_quantity(objectives[k], rep, shape_values[k], objectives.size() == 1);
    if (!v) return std::nullopt;
    q.push_back(objectives[k].maximise ? -*v : *v);
  }
  if (q.size() == 1) return q[0];
  const auto scales = config.pareto_scales();
  const double w = config.pareto.weight;
  return w * q[0] / scales[0] + (1.0 - w) * q[1] / scales[1];
}

/// The shape quantities of the objectives (NaN for measured ones), on unit-diameter spheres.
std::vector<double> shape_values(const std::vector<Objective>& objectives, const geometry::Cluster& unit_cluster) {
  std::vector<double> out;
  for (const auto& o : objectives) {
    if (!o.from_shape()) {
      out.push_back(NAN);
      continue;
    }
    const double raw = geometry::geometric_objective(o.geometric, unit_cluster);
    out.push_back(o.geometric == geometry::GeometricObjective::MaxSumDist ? -raw : raw);
  }
  return out;
}

json mean_and_stderr(const std::vector<double>& v) {
  if (v.empty()) return {{"mean", nullptr}, {"stderr", nullptr}, {"n", 0}};
  const opt::ReplicateStats s = opt::replicate_stats(v);
  return {{"mean", s.mean},
          {"stderr", s.n > 1 ? json(s.sd / std::sqrt(static_cast<double>(s.n))) : json(nullptr)},
          {"n", s.n}};
}

/// The replicates' values that count: each one's fitness (before the bound) and its
/// objectives' quantities, for the replicates that gave all of them, in replicate order.
struct ObjectiveValues {
  std::vector<double> fitness;
  std::vector<std::vector<double>> quantities;  ///< per objective
};

ObjectiveValues objective_values(const CampaignConfig& config, const std::vector<Objective>& objectives,
                                 const std::vector<json>& replicates, const std::vector<double>& shape) {
  ObjectiveValues v;
  v.quantities.resize(objectives.size());
  for (const auto& r : replicates) {
    const auto f = replicate_fitness(config, objectives, r, shape);
    if (!f) continue;  // failed, or missing one of the quantities
    v.fitness.push_back(*f);
    for (std::size_t k = 0; k < objectives.size(); ++k)
      v.quantities[k].push_back(*replicate_quantity(objectives[k], r, shape[k], objectives.size() == 1));
  }
  return v;
}

/// quantity, quantity_stderr, quantity<suffix> (and quantity2... in two-objective mode).
void put_quantities(json& j, const ObjectiveValues& v, const std::string& suffix) {
  for (std::size_t k = 0; k < v.quantities.size(); ++k) {
    const json m = mean_and_stderr(v.quantities[k]);
    const std::string key = k == 0 ? "quantity" : "quantity2";
    j[key] = m["mean"];
    j[key + "_stderr"] = m["stderr"];
    j[key + suffix] = v.quantities[k];
  }
}

/// Aggregates a candidate's replicates into its ledger record. `x` is the candidate as the
/// optimiser asked for it, `evaluated` the blueprint that was run (snapped or the same).
json finalize_candidate(const CampaignConfig& config, long generation, int candidate, const Eigen::VectorXd& x,
                        const std::vector<double>& evaluated, const std::vector<json>& replicates, long sequence) {
  const std::vector<Objective> objectives = config.objectives();
  std::vector<std::string> messages, run_dirs, ids;
  double wall = 0, core = 0;
  for (const auto& r : replicates) {
    ids.push_back(r["id"]);
    wall += r.value("wall_seconds", 0.0);
    core += r.value("core_seconds", 0.0);
    if (!r.value("run_dir", std::string()).empty()) run_dirs.push_back(r["run_dir"]);
    if (r["status"] != "ok") messages.push_back(r["id"].get<std::string>() + ": " + r.value("message", std::string("failed")));
  }
  const std::vector<double> angles(x.data(), x.data() + x.size());
  json record = {{"id", candidate_id(generation, candidate)},
                 {"kind", "evaluation"},
                 {"evaluation", sequence},
                 {"generation", generation},
                 {"candidate", angles},
                 {"index", candidate},
                 {"replicates", ids},
                 {"wall_seconds", wall},
                 {"core_seconds", core},
                 {"run_dirs", run_dirs}};
  const auto bp = geometry::Blueprint::from_angles(evaluated);
  const auto cluster = geometry::build_cluster(bp, sphere_radius_for(config));
  const auto unit_cluster = geometry::build_cluster(bp, 0.5);
  record["blueprint"] = {{"n_spheres", bp.n_spheres()}, {"angles", evaluated}};
  if (evaluated != angles) {
    record["snapped"] = true;
    record["contacts_before_snap"] =
        geometry::contact_pairs(geometry::build_cluster(geometry::Blueprint::from_angles(angles), 0.5)).size();
  }
  record["centers"] = io::cluster_to_json(cluster)["centers"];
  record["sphere_radius"] = cluster.sphere_radius;
  record["descriptors"] = io::descriptors_to_json(geometry::describe(unit_cluster));
  record["periodic_bound_factor"] = geometry::periodic_bound_factor(angles);
  const std::vector<double> shape = shape_values(objectives, unit_cluster);

  // Every quantity the runs measured, whatever the objective (more objectives from one run).
  json quantities = json::object();
  if (config.dem())
    for (const auto& name : dem_quantities()) {
      std::vector<double> v;
      for (const auto& r : replicates) {
        if (r["status"] != "ok") continue;
        if (name == "youngs_modulus_Pa") v.push_back(r["value"].get<double>());
        else if (r.contains("details") && r["details"].contains(name) && r["details"][name].is_number())
          v.push_back(r["details"][name].get<double>());
      }
      if (!v.empty()) quantities[name] = mean_and_stderr(v);
    }
  const ObjectiveValues v = objective_values(config, objectives, replicates, shape);
  record["quantities"] = quantities;
  if (v.fitness.empty()) {
    record["status"] = "failed";
    record["message"] = messages.empty() ? std::string("no replicate gave the objective's quantity") : messages.front();
    record["quantity"] = nullptr;
    record["quantity_stderr"] = nullptr;
    if (objectives.size() > 1) record["quantity2"] = nullptr;
    record["fitness"] = config.fitness.failure_penalty ? json(*config.fitness.failure_penalty) : json(nullptr);
    return record;
  }
  record["status"] = "ok";
  record["message"] = messages.empty() ? "" : std::to_string(messages.size()) + " replicate(s) failed: " + messages.front();
  put_quantities(record, v, "_replicates");
  record["fitness_replicates"] = v.fitness;
  const double mean = opt::replicate_stats(v.fitness).mean;
  record["fitness"] = geometry::apply_periodic_bound(mean, record["periodic_bound_factor"].get<double>());
  return record;
}

double told_fitness(const json& record) {
  if (record["fitness"].is_number()) return record["fitness"].get<double>();
  return std::numeric_limits<double>::infinity();  // a failure ranks last
}

json replicate_record(const Task& task, const TaskResult& r) {
  return {{"id", task.id},         {"kind", "replicate"},     {"generation", task.generation},
          {"candidate", task.candidate}, {"replicate", task.replicate}, {"seed", task.seed},
          {"x", task.x},           {"status", r.ok ? "ok" : "failed"},
          {"value", r.ok ? json(r.value) : json(nullptr)}, {"message", r.message},
          {"wall_seconds", r.wall_seconds}, {"core_seconds", r.core_seconds},
          {"run_dir", r.run_dir},  {"details", r.details}};
}

void remove_run_dir(const fs::path& dir, const std::string& run_dir) {
  if (run_dir.empty()) return;
  const fs::path p = fs::path(run_dir).is_absolute() ? fs::path(run_dir) : dir / run_dir;
  std::error_code ec;
  fs::remove_all(p, ec);
}

/// Running totals over the ledger's evaluation records.
struct Stats {
  long evaluations = 0, failed = 0, simulations = 0;
  double core_seconds = 0;
  std::optional<json> best;

  void add(const json& r) {
    if (r.value("kind", "") != "evaluation") return;
    ++evaluations;
    core_seconds += r.value("core_seconds", 0.0);
    simulations += static_cast<long>(r.value("replicates", json::array()).size());
    if (r["status"] != "ok") {
      ++failed;
      return;
    }
    if (!best || told_fitness(r) < told_fitness(*best)) best = r;
  }
};

Stats ledger_stats(const Ledger& ledger) {
  Stats s;
  for (const auto& r : ledger.records()) s.add(r);
  return s;
}

void append_log(const fs::path& dir, const std::string& line) {
  std::ofstream log(dir / "campaign.log", std::ios::app);
  log << line << '\n';
}

std::string fmt_probability(double p) {
  std::ostringstream out;
  out << std::setprecision(3) << p;
  return out.str();
}

std::string format_duration(double seconds) {
  if (seconds < 0) return "?";
  std::ostringstream out;
  if (seconds < 120) out << std::fixed << std::setprecision(0) << seconds << " s";
  else if (seconds < 7200) out << std::fixed << std::setprecision(1) << seconds / 60 << " min";
  else out << std::fixed << std::setprecision(1) << seconds / 3600 << " h";
  return out.str();
}

void write_best(const fs::path& dir, const CampaignConfig& config, const json& best, const opt::Optimizer& optimizer) {
  const Objective objective = config.objective();
  json j = {{"id", best["id"]},
            {"objective", objective.name},
            {"quantity_name", objective.quantity},
            {"fitness", best["fitness"]},
            {"quantity", best["quantity"]},
            {"quantity_stderr", best["quantity_stderr"]},
            {"angles", best["blueprint"]["angles"]},
            {"candidate_angles", best["candidate"]},
            {"n_spheres", best["blueprint"]["n_spheres"]},
            {"centers", best["centers"]},
            {"sphere_radius", best["sphere_radius"]},
            {"descriptors", best["descriptors"]},
            {"quantities", best.value("quantities", json::object())},
            {"generation", best["generation"]},
            {"evaluation", best["evaluation"]}};
  if (const auto second = config.second_objective()) {
    j["second_objective"] = second->name;
    j["quantity2_name"] = second->quantity;
    j["quantity2"] = best["quantity2"];
    j["quantity2_stderr"] = best["quantity2_stderr"];
  }
  const auto s = optimizer.summary();
  const std::vector<double> mean(s.mean.data(), s.mean.data() + s.mean.size());
  const std::vector<double> mean_evaluated = evaluated_angles(config, mean);
  j["optimizer_mean_angles"] = mean;
  if (mean_evaluated != mean) j["optimizer_mean_snapped_angles"] = mean_evaluated;
  j["optimizer_mean_descriptors"] = io::descriptors_to_json(
      geometry::describe(geometry::build_cluster(geometry::Blueprint::from_angles(mean_evaluated), 0.5)));
  j["note"] = config.dem() || objective.surrogate
                  ? "With a noisy fitness the best single evaluation is optimistically biased; "
                    "optimizer_mean_angles is the search distribution's centre, and final.json (final_stage) the "
                    "re-measured winner."
                  : "";
  if (fs::exists(dir / "final.json")) {
    const json f = io::read_json(dir / "final.json");
    if (f.value("complete", false)) j["final_stage"] = f["winner"];
  }
  io::write_json(dir / "best.json", j);
}

/// The best shape of a generation as VTK (a few hundred bytes), and as STL too when it is
/// the campaign's new best by more than 1e-4 relative over the last STL written (so the
/// converging tail of a long geometric campaign does not write hundreds of identical meshes).
/// best.stl / best.vtk always hold the current best.
void write_generation_shape(const fs::path& dir, const json& record, bool new_best, double& last_stl_fitness) {
  const auto bp = geometry::Blueprint::from_angles(record["blueprint"]["angles"].get<std::vector<double>>());
  const double radius = record["sphere_radius"].get<double>();
  const auto cluster = geometry::build_cluster(bp, radius);
  char name[64];
  std::snprintf(name, sizeof name, "gen_%04ld_best", record["generation"].get<long>());
  io::write_file(dir / "shapes" / (std::string(name) + ".vtk"),
                 [&](std::ostream& out) { io::write_vtk(cluster, out, record["id"].get<std::string>()); });
  if (!new_best) return;
  const double f = told_fitness(record);
  const bool stl = std::isnan(last_stl_fitness) || f < last_stl_fitness - 1e-4 * std::abs(last_stl_fitness);
  if (stl) last_stl_fitness = f;
  // SI campaigns are in metres, geometric ones in unit diameters (printed at 5 mm spheres).
  const double mm_per_unit = radius < 0.1 ? 1000.0 : 5.0;
  if (stl)
    io::write_file(dir / "shapes" / (std::string(name) + ".stl"),
                   [&](std::ostream& out) { io::write_stl(cluster, out, mm_per_unit, 2, name); });
  io::write_file(dir / "best.stl", [&](std::ostream& out) { io::write_stl(cluster, out, mm_per_unit, 2, "best"); });
  io::write_file(dir / "best.vtk", [&](std::ostream& out) { io::write_vtk(cluster, out, record["id"].get<std::string>()); });
}

}  // namespace

json to_json(const CampaignSummary& s) {
  return {{"directory", s.directory.string()}, {"termination", s.termination}, {"generations", s.generations},
          {"evaluations", s.evaluations},     {"evaluated_now", s.evaluated_now}, {"failed", s.failed},
          {"best_fitness", s.best_fitness},   {"best_quantity", s.best_quantity}, {"best_stderr", s.best_stderr},
          {"best_angles", s.best_angles},     {"best_id", s.best_id},           {"core_hours", s.core_hours},
          {"wall_seconds", s.wall_seconds}};
}

Campaign Campaign::create(const CampaignConfig& config, const fs::path& dir) {
  if (fs::exists(dir / "config.json") || fs::exists(dir / "evaluations.jsonl"))
    throw InputError(dir.string() + ": already holds a campaign (continue it with `granevo resume " + dir.string() +
                     "`, or choose another --out)");
  const std::vector<double> x0 = config.start();
  auto optimizer = opt::make_optimizer(config.optimizer_options(), Eigen::Map<const Eigen::VectorXd>(x0.data(), x0.size()),
                                       "optimizer");
  fs::create_directories(dir);
  io::write_json(dir / "config.json", config.to_json());
  const Objective o = config.objective();
  json known = nullptr;
  if (o.from_shape() && !config.second_objective_name)
    if (auto v = geometry::known_optimum(o.geometric, config.n_spheres)) known = o.maximise ? -*v : *v;
  json header = {{"name", config.name},
                 {"known_optimum", known},
                 {"objective", o.name},
                 {"quantity", o.quantity},
                 {"quantity_label", o.quantity_label},
                 {"display_scale", o.display_scale},
                 {"display_unit", o.display_unit},
                 {"sense", o.maximise ? "maximise" : "minimise"},
                 {"dem", config.dem()},
                 {"noisy", config.dem() || o.surrogate},
                 {"n_spheres", config.n_spheres}};
  if (const auto second = config.second_objective())
    header["second"] = {{"objective", second->name},
                        {"quantity", second->quantity},
                        {"quantity_label", second->quantity_label},
                        {"display_scale", second->display_scale},
                        {"display_unit", second->display_unit},
                        {"sense", second->maximise ? "maximise" : "minimise"},
                        {"weight", config.pareto.weight},
                        {"scales", config.pareto_scales()}};
  io::write_json(dir / "campaign.json", header);
  io::write_json(dir / "checkpoint.json",
                 {{"format", kCheckpointFormat}, {"generation", 1}, {"optimizer", optimizer->state()}});
  append_log(dir, "created campaign '" + config.name + "' (" + o.name +
                      (config.second_objective_name ? " and " + *config.second_objective_name : std::string()) +
                      ", n = " + std::to_string(config.n_spheres) + ")");
  if (config.dem())
    append_log(dir, "triaxial protocol preset: " + config.triaxial.value("preset", std::string("fitness")) +
                        (config.objective().needs_full_protocol ||
                                 (config.second_objective() && config.second_objective()->needs_full_protocol)
                             ? " (the objective needs the curve past its peak)"
                             : ""));
  return Campaign(config, dir);
}

Campaign Campaign::open(const fs::path& dir) {
  if (!fs::exists(dir / "config.json"))
    throw InputError(dir.string() + ": holds no campaign (no config.json); start one with `granevo evolve CONFIG --out " +
                     dir.string() + "`");
  if (!fs::exists(dir / "checkpoint.json"))
    throw InputError(dir.string() + ": has no checkpoint.json; the campaign folder is damaged");
  return Campaign(CampaignConfig::from_json(io::read_json(dir / "config.json"), ""), dir);
}

namespace {

/// The noise of one replicate's fitness for racing: pooled over the candidates of earlier
/// generations with several replicates (deterministic: only finished generations count),
/// with a prior of noise_cv_prior x |typical value| weighing as 10 degrees of freedom.
double racing_noise_sd(const Ledger& ledger, long generation, double prior_sd) {
  double ss = 0.0;
  long dof = 0;
  for (const auto& r : ledger.records()) {
    if (r.value("kind", "") != "evaluation" || r["generation"].get<long>() >= generation) continue;
    if (!r.contains("fitness_replicates")) continue;
    const auto v = r["fitness_replicates"].get<std::vector<double>>();
    if (v.size() < 2) continue;
    const opt::ReplicateStats st = opt::replicate_stats(v);
    ss += st.sd * st.sd * (st.n - 1);
    dof += st.n - 1;
  }
  constexpr double prior_dof = 10.0;
  return std::sqrt((ss + prior_dof * prior_sd * prior_sd) / (static_cast<double>(dof) + prior_dof));
}

/// The final stage's shapes: the search distribution's centre (if asked) and the best
/// candidates by their measured fitness, one per distinct shape. Deterministic from the
/// ledger and the optimiser's state.
struct Finalist {
  std::string label;            ///< "distribution centre" or the candidate's id
  std::vector<double> angles;   ///< blueprint evaluated (snapped where the campaign snaps)
  double search_fitness = NAN;  ///< the value the search measured (NaN for the centre)
};

std::vector<Finalist> choose_finalists(const CampaignConfig& config, const Ledger& ledger, const opt::Optimizer& optimizer) {
  std::vector<Finalist> out;
  std::vector<geometry::Cluster> shapes;
  const double tol = config.final_stage.distinct_shape_distance;
  auto add = [&](Finalist f) {
    const auto cluster = geometry::build_cluster(geometry::Blueprint::from_angles(f.angles), 0.5);
    for (const auto& s : shapes)
      if (geometry::shape_distance(s, cluster) <= tol) return;
    shapes.push_back(cluster);
    out.push_back(std::move(f));
  };
  if (config.final_stage.include_mean) {
    const auto s = optimizer.summary();
    add({"distribution centre", evaluated_angles(config, std::vector<double>(s.mean.data(), s.mean.data() + s.mean.size())), NAN});
  }
  std::vector<const json*> ranked;
  for (const auto& r : ledger.records())
    if (r.value("kind", "") == "evaluation" && r["status"] == "ok") ranked.push_back(&r);
  std::stable_sort(ranked.begin(), ranked.end(),
                   [](const json* a, const json* b) { return told_fitness(*a) < told_fitness(*b); });
  for (const json* r : ranked) {
    if (static_cast<int>(out.size()) >= config.final_stage.candidates) break;
    add({(*r)["id"].get<std::string>(), (*r)["blueprint"]["angles"].get<std::vector<double>>(), told_fitness(*r)});
  }
  return out;
}

}  // namespace

CampaignSummary Campaign::run(BatchEvaluator& evaluator, const Fitness& fitness, const CampaignCallbacks& callbacks) {
  const auto wall0 = std::chrono::steady_clock::now();
  const Objective objective = config_.objective();
  const std::vector<Objective> objectives = config_.objectives();
  Ledger ledger(dir_ / "evaluations.jsonl");
  if (ledger.repaired_bytes() > 0)
    append_log(dir_, "ledger: dropped a torn last line of " + std::to_string(ledger.repaired_bytes()) +
                         " bytes (the previous run was killed while writing it)");
  json checkpoint = io::read_json(dir_ / "checkpoint.json");
  if (checkpoint.value("format", 0) != kCheckpointFormat)
    throw InputError((dir_ / "checkpoint.json").string() + ": unknown checkpoint format");
  auto optimizer = opt::restore_optimizer(checkpoint.at("optimizer"));
  long generation = checkpoint.at("generation").get<long>();
  Stats stats = ledger_stats(ledger);
  const long resumed_with = stats.evaluations;
  if (resumed_with > 0) append_log(dir_, "resuming at generation " + std::to_string(generation) + " with " +
                                             std::to_string(resumed_with) + " evaluations in the ledger");

  CampaignSummary summary;
  summary.directory = dir_;
  const long budget_evals = config_.budget.max_evaluations;
  long evaluated_now = 0;

  auto make_progress = [&](const Stats& stats) {
    Progress p;
    p.generation = generation;
    p.evaluations = stats.evaluations;
    p.budget = budget_evals;
    p.failed = stats.failed;
    if (stats.best) {
      p.has_best = true;
      p.best_quantity = (*stats.best)["quantity"].get<double>();
      p.best_stderr = (*stats.best)["quantity_stderr"].is_number() ? (*stats.best)["quantity_stderr"].get<double>() : 0.0;
    }
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
    if (evaluated_now > 0) {
      p.seconds_per_evaluation = elapsed / static_cast<double>(evaluated_now);
      if (budget_evals > 0) p.eta_seconds = p.seconds_per_evaluation * static_cast<double>(budget_evals - stats.evaluations);
    }
    std::ostringstream line;
    line << "gen " << generation << "  evals " << stats.evaluations;
    if (budget_evals > 0) line << "/" << budget_evals;
    if (p.has_best) {
      line << "  best " << std::setprecision(5) << p.best_quantity * objective.display_scale;
      if (p.best_stderr > 0) line << " +- " << std::setprecision(2) << p.best_stderr * objective.display_scale;
      line << objective.display_unit;
    }
    if (stats.failed) line << "  failed " << stats.failed;
    if (evaluated_now > 0) line << "  " << format_duration(p.seconds_per_evaluation) << "/eval";
    if (p.eta_seconds >= 0) line << "  ETA " << format_duration(p.eta_seconds);
    p.line = line.str();
    return p;
  };

  // Runs the tasks not yet in the ledger; every result goes to the ledger at once and to
  // `finished`. Tasks already in the ledger are taken from it (their x must match).
  std::set<int> touched;  // candidates of this generation with a replicate evaluated in this call
  auto run_tasks = [&](const std::vector<Task>& tasks, std::map<int, std::vector<json>>& finished,
                       const std::function<void(int)>& on_candidate_result) {
    std::vector<Task> pending;
    for (const auto& task : tasks) {
      if (const json* done = ledger.find(task.id)) {
        if ((*done)["x"].get<std::vector<double>>() != task.x)
          throw std::logic_error("ledger entry " + task.id + " was evaluated at another point than the checkpoint "
                                 "asks for: the ledger does not belong to this checkpoint");
        finished[task.candidate].push_back(*done);
      } else {
        pending.push_back(task);
      }
    }
    std::map<std::string, const Task*> by_id;
    for (const auto& t : pending) by_id[t.id] = &t;
    evaluator.evaluate(pending, fitness, [&](const TaskResult& result) {
      const Task& task = *by_id.at(result.id);
      json record = replicate_record(task, result);
      if (task.generation < 0) record["stage"] = "final";
      ledger.append(record);
      finished[task.candidate].push_back(record);
      touched.insert(task.candidate);
      if (on_candidate_result) on_candidate_result(task.candidate);
    });
    // Results arrive in any order (MPI); every statistic is taken in replicate order, so a
    // serial, a resumed and an MPI campaign sum the same numbers in the same order.
    for (auto& [c, list] : finished)
      std::stable_sort(list.begin(), list.end(),
                       [](const json& a, const json& b) { return a["replicate"].get<int>() < b["replicate"].get<int>(); });
  };

  std::string termination;
  auto last_plots = std::chrono::steady_clock::now();
  auto last_log = last_plots - std::chrono::seconds(10);
  auto last_report = last_log;
  double last_stl_fitness = NAN;
  while (true) {
    if (optimizer->done()) {
      termination = opt::to_string(optimizer->summary().termination);
      break;
    }
    if (config_.budget.max_core_hours > 0 && stats.core_seconds / 3600.0 >= config_.budget.max_core_hours) {
      termination = "core-hours budget";
      break;
    }
    if (config_.budget.max_simulations > 0 && stats.simulations >= config_.budget.max_simulations) {
      termination = "simulations budget";
      break;
    }
    if (config_.budget.target && stats.best) {
      const double q = (*stats.best)["quantity"].get<double>();
      if (objective.maximise ? q >= *config_.budget.target : q <= *config_.budget.target) {
        termination = "target reached";
        break;
      }
    }

    const std::vector<Eigen::VectorXd> xs = optimizer->ask();
    if (xs.empty()) {
      termination = opt::to_string(optimizer->summary().termination);
      break;
    }
    const int n_candidates = static_cast<int>(xs.size());
    std::vector<std::vector<double>> asked(n_candidates), evaluated(n_candidates);
    for (int c = 0; c < n_candidates; ++c) {
      asked[c].assign(xs[c].data(), xs[c].data() + xs[c].size());
      evaluated[c] = evaluated_angles(config_, asked[c]);
    }
    std::map<int, std::vector<json>> finished;  // candidate -> replicate records
    touched.clear();
    std::vector<int> planned(n_candidates, config_.fitness.replicates);  // replicates asked for so far
    long sequence = stats.evaluations;
    auto finalize = [&](int c) {
      const std::string id = candidate_id(generation, c);
      if (ledger.find(id)) return;
      const json record = finalize_candidate(config_, generation, c, xs[c], evaluated[c], finished[c], ++sequence);
      ledger.append(record);
      stats.add(record);
      if (config_.outputs.keep_runs == "none" || (config_.outputs.keep_runs == "failed" && record["status"] == "ok"))
        for (const auto& run_dir : record["run_dirs"]) remove_run_dir(dir_, run_dir.get<std::string>());
      const Progress p = make_progress(stats);
      // The log gets every slow or failed evaluation, and fast ones at most once a second.
      const auto now = std::chrono::steady_clock::now();
      const bool failed = record["status"] != "ok";
      if (failed || record["wall_seconds"].get<double>() >= 1.0 || now - last_log >= std::chrono::seconds(1)) {
        last_log = now;
        append_log(dir_, p.line + (failed ? "  [" + id + " failed: " + record["message"].get<std::string>() + "]" : ""));
      }
      if (callbacks.progress) callbacks.progress(p);
    };
    auto make_tasks = [&](int c, int from, int to) {
      std::vector<Task> tasks;
      for (int r = from; r < to; ++r)
        tasks.push_back({replicate_id(generation, c, r), static_cast<int>(generation), c, r, evaluated[c],
                         replicate_seed(config_, generation, c, r)});
      return tasks;
    };
    const bool racing = config_.fitness.racing.enabled && n_candidates >= 3;
    {
      std::vector<Task> tasks;
      for (int c = 0; c < n_candidates; ++c)
        for (auto& t : make_tasks(c, 0, planned[c])) tasks.push_back(std::move(t));
      run_tasks(tasks, finished, [&](int c) {
        if (!racing && static_cast<int>(finished[c].size()) == planned[c]) {
          ++evaluated_now;
          std::stable_sort(finished[c].begin(), finished[c].end(), [](const json& a, const json& b) {
            return a["replicate"].get<int>() < b["replicate"].get<int>();
          });
          finalize(c);
        }
      });
    }
    if (racing) {
      // Rounds of one more packing for every candidate whose side of the selection boundary
      // is uncertain; each round's decision depends only on finished values, so a resumed or
      // an MPI campaign makes the same decisions.
      const int mu = n_candidates / 2;
      while (true) {
        std::vector<std::vector<double>> values(n_candidates);
        double typical = 0.0;
        int counted = 0;
        for (int c = 0; c < n_candidates; ++c) {
          const auto unit = geometry::build_cluster(geometry::Blueprint::from_angles(evaluated[c]), 0.5);
          values[c] = objective_values(config_, objectives, finished[c], shape_values(objectives, unit)).fitness;
          if (!values[c].empty()) {
            typical += std::abs(values[c].front());
            ++counted;
          }
        }
        if (counted == 0) break;
        const double prior = config_.fitness.racing.noise_cv_prior * typical / counted;
        const double sd = racing_noise_sd(ledger, generation, prior);
        opt::RacingOptions ro;
        ro.max_replicates = config_.fitness.racing.max_replicates;
        ro.confidence_z = config_.fitness.racing.confidence_z;
        // A candidate's replicate count is what was planned (failed replicates count too).
        std::vector<int> more;
        for (int c : opt::racing_candidates(values, mu, sd, ro))
          if (planned[c] < ro.max_replicates) more.push_back(c);
        if (more.empty()) break;
        std::vector<Task> tasks;
        for (int c : more) {
          for (auto& t : make_tasks(c, planned[c], planned[c] + 1)) tasks.push_back(std::move(t));
          ++planned[c];
        }
        run_tasks(tasks, finished, {});
      }
      for (int c = 0; c < n_candidates; ++c) {
        if (!ledger.find(candidate_id(generation, c)) && touched.count(c)) ++evaluated_now;
        finalize(c);
      }
    }
    std::vector<double> f;
    for (int c = 0; c < n_candidates; ++c) {
      finalize(c);  // candidates whose replicates all came from the ledger
      f.push_back(told_fitness(*ledger.find(candidate_id(generation, c))));
    }
    optimizer->tell(xs, f);
    // Where the search distribution's centre is now (the convergence diagnostic of a noisy
    // campaign: its drift, not the luckiest value). Kept out of the ledger, in centres.jsonl:
    // a generation redone after a kill appends the same line again (readers keep the last).
    {
      const auto s = optimizer->summary();
      const std::vector<double> mean(s.mean.data(), s.mean.data() + s.mean.size());
      const std::vector<double> mean_eval = evaluated_angles(config_, mean);
      long simulations = 0;
      for (int c = 0; c < n_candidates; ++c) simulations += static_cast<long>(finished[c].size());
      const json line = {{"generation", generation},
                         {"mean_angles", mean},
                         {"mean_evaluated_angles", mean_eval},
                         {"sigma", s.sigma},
                         {"simulations", simulations},
                         {"mean_descriptors", io::descriptors_to_json(geometry::describe(
                                                  geometry::build_cluster(geometry::Blueprint::from_angles(mean_eval), 0.5)))}};
      std::ofstream centres(dir_ / "centres.jsonl", std::ios::app);
      centres << line.dump() << '\n';
    }
    ++generation;
    ledger.sync();  // the checkpoint never runs ahead of the ledger on disk
    io::write_json(dir_ / "checkpoint.json",
                   {{"format", kCheckpointFormat}, {"generation", generation}, {"optimizer", optimizer->state()}});

    if (stats.best) write_best(dir_, config_, *stats.best, *optimizer);
    if (config_.outputs.shapes) {
      const json* gen_best = nullptr;
      for (int c = 0; c < n_candidates; ++c) {
        const json* r = ledger.find(candidate_id(generation - 1, c));
        if (r && (*r)["status"] == "ok" && (!gen_best || told_fitness(*r) < told_fitness(*gen_best))) gen_best = r;
      }
      if (gen_best) write_generation_shape(dir_, *gen_best, stats.best && (*stats.best)["id"] == (*gen_best)["id"],
                               last_stl_fitness);
    }
    // Report every 10 s, plots every minute (both read the whole ledger), and at the end.
    const auto now = std::chrono::steady_clock::now();
    const bool plots_due = config_.outputs.plots && now - last_plots > std::chrono::seconds(60);
    if (plots_due) last_plots = now;
    if (plots_due || now - last_report > std::chrono::seconds(10)) {
      last_report = now;
      write_report(dir_, plots_due);
    }
    if (callbacks.after_generation && !callbacks.after_generation(generation - 1)) {
      termination = "stopped by the caller";
      break;
    }
  }

  // The final stage: the most promising shapes re-measured on fresh packings.
  double final_core_seconds = 0.0;
  if (termination != "stopped by the caller" && config_.final_stage.candidates > 0 && stats.best) {
    const std::vector<Finalist> finalists = choose_finalists(config_, ledger, *optimizer);
    std::vector<Task> tasks;
    for (int k = 0; k < static_cast<int>(finalists.size()); ++k)
      for (int r = 0; r < config_.final_stage.replicates; ++r)
        tasks.push_back({final_id(k, r), -1, k, r, finalists[k].angles, final_seed(config_, r)});
    append_log(dir_, "final stage: " + std::to_string(finalists.size()) + " shapes x " +
                         std::to_string(config_.final_stage.replicates) + " fresh packings");
    std::map<int, std::vector<json>> finished;
    run_tasks(tasks, finished, {});
    std::vector<std::vector<double>> values(finalists.size());
    json list = json::array();
    for (int k = 0; k < static_cast<int>(finalists.size()); ++k) {
      const auto unit = geometry::build_cluster(geometry::Blueprint::from_angles(finalists[k].angles), 0.5);
      const auto shape = shape_values(objectives, unit);
      const ObjectiveValues v = objective_values(config_, objectives, finished[k], shape);
      values[k] = v.fitness;
      double core = 0;
      for (const auto& r : finished[k]) core += r.value("core_seconds", 0.0);
      final_core_seconds += core;
      json entry = {{"label", finalists[k].label},
                    {"angles", finalists[k].angles},
                    {"centers", io::cluster_to_json(geometry::build_cluster(
                                    geometry::Blueprint::from_angles(finalists[k].angles), sphere_radius_for(config_)))["centers"]},
                    {"descriptors", io::descriptors_to_json(geometry::describe(unit))},
                    {"search_fitness", std::isfinite(finalists[k].search_fitness) ? json(finalists[k].search_fitness) : json(nullptr)},
                    {"replicates", finished[k].size()},
                    {"core_seconds", core},
                    {"fitness_values", values[k]}};
      put_quantities(entry, v, "_values");
      list.push_back(entry);
    }
    const opt::FinalRanking ranking = opt::rank_final(values);
    json final_json = {{"complete", true},
                       {"finalists", list},
                       {"replicates_per_shape", config_.final_stage.replicates},
                       {"pooled_sd_of_fitness", ranking.pooled_sd},
                       {"core_seconds", final_core_seconds},
                       {"search_core_seconds", stats.core_seconds},
                       {"winner", nullptr}};
    if (ranking.winner >= 0) {
      json w = list[ranking.winner];
      w["index"] = ranking.winner;
      w["probability_better_than_runner_up"] = ranking.probability_winner_better;
      w["probability_better_than_runner_up_shrunk"] = ranking.probability_winner_better_shrunk;
      w["runner_up"] = ranking.runner_up >= 0 ? list[ranking.runner_up]["label"] : json(nullptr);
      final_json["winner"] = w;
      final_json["order"] = ranking.order;
      final_json["probability_winner_better"] = ranking.probability_winner_better;
      final_json["probability_winner_better_shrunk"] = ranking.probability_winner_better_shrunk;
      final_json["spread_of_true_values"] = ranking.tau;
    }
    io::write_json(dir_ / "final.json", final_json);
    if (stats.best) write_best(dir_, config_, *stats.best, *optimizer);
    if (ranking.winner >= 0)
      append_log(dir_, "final stage: winner " + list[ranking.winner]["label"].get<std::string>() +
                           ", P(better than the runner-up) = " + fmt_probability(ranking.probability_winner_better));
  }

  summary.termination = termination;
  summary.generations = generation - 1;
  summary.evaluations = stats.evaluations;
  summary.evaluated_now = evaluated_now;
  summary.failed = stats.failed;
  summary.core_hours = (stats.core_seconds + final_core_seconds) / 3600.0;
  if (stats.best) {
    summary.best_fitness = told_fitness(*stats.best);
    summary.best_quantity = (*stats.best)["quantity"].get<double>();
    summary.best_stderr = (*stats.best)["quantity_stderr"].is_number() ? (*stats.best)["quantity_stderr"].get<double>() : 0;
    summary.best_angles = (*stats.best)["blueprint"]["angles"].get<std::vector<double>>();
    summary.best_id = (*stats.best)["id"];
  }
  summary.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  json final_checkpoint = io::read_json(dir_ / "checkpoint.json");
  final_checkpoint["termination"] = termination;
  final_checkpoint["finished"] = termination != "stopped by the caller";
  io::write_json(dir_ / "checkpoint.json", final_checkpoint);
  io::write_json(dir_ / "summary.json", to_json(summary));
  append_log(dir_, "stopped: " + termination + " after " + std::to_string(stats.evaluations) + " evaluations");
  write_report(dir_, config_.outputs.plots);
  return summary;
}

}  // namespace granevo::campaign
