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
#include <sstream>

#include "granevo/campaign/ledger.hpp"
#include "granevo/error.hpp"
#include "granevo/geometry/cluster.hpp"
#include "granevo/geometry/descriptors.hpp"
#include "granevo/geometry/objectives.hpp"
#include "granevo/io/cluster_io.hpp"
#include "granevo/io/files.hpp"
#include "granevo/opt/optimizer.hpp"
#include "granevo/seeds.hpp"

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

double sphere_radius_for(const CampaignConfig& c) {
  if (!c.objective().dem) return 0.5;
  return c.triaxial.contains("particles") && c.triaxial["particles"].contains("sphere_radius_m")
             ? c.triaxial["particles"]["sphere_radius_m"].get<double>()
             : 2.5e-3;
}

/// Aggregates a candidate's replicates into its ledger record.
json finalize_candidate(const CampaignConfig& config, const Objective& objective, long generation, int candidate,
                        const Eigen::VectorXd& x, const std::vector<json>& replicates, long sequence) {
  std::vector<double> values;
  std::vector<std::string> messages, run_dirs, ids;
  double wall = 0, core = 0;
  for (const auto& r : replicates) {
    ids.push_back(r["id"]);
    wall += r.value("wall_seconds", 0.0);
    core += r.value("core_seconds", 0.0);
    if (!r.value("run_dir", std::string()).empty()) run_dirs.push_back(r["run_dir"]);
    if (r["status"] == "ok") values.push_back(r["value"].get<double>());
    else messages.push_back(r["id"].get<std::string>() + ": " + r.value("message", std::string("failed")));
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
  const auto bp = geometry::Blueprint::from_angles(angles);
  const auto cluster = geometry::build_cluster(bp, sphere_radius_for(config));
  record["blueprint"] = {{"n_spheres", bp.n_spheres()}, {"angles", angles}};
  record["centers"] = io::cluster_to_json(cluster)["centers"];
  record["sphere_radius"] = cluster.sphere_radius;
  record["descriptors"] = io::descriptors_to_json(geometry::describe(geometry::build_cluster(bp, 0.5)));
  record["periodic_bound_factor"] = geometry::periodic_bound_factor(angles);
  if (values.empty()) {
    record["status"] = "failed";
    record["message"] = messages.empty() ? std::string("no replicate finished") : messages.front();
    record["quantity"] = nullptr;
    record["quantity_stderr"] = nullptr;
    record["fitness"] = config.fitness.failure_penalty ? json(*config.fitness.failure_penalty) : json(nullptr);
    return record;
  }
  double mean = 0;
  for (double v : values) mean += v;
  mean /= static_cast<double>(values.size());
  double var = 0;
  for (double v : values) var += (v - mean) * (v - mean);
  const double sd = values.size() > 1 ? std::sqrt(var / static_cast<double>(values.size() - 1)) : 0.0;
  record["status"] = "ok";
  record["message"] = messages.empty() ? "" : std::to_string(messages.size()) + " replicate(s) failed: " + messages.front();
  record["quantity"] = mean;
  record["quantity_stderr"] = values.size() > 1 ? json(sd / std::sqrt(static_cast<double>(values.size()))) : json(nullptr);
  record["quantity_replicates"] = values;
  const double signed_value = objective.maximise ? -mean : mean;
  record["fitness"] = geometry::apply_periodic_bound(signed_value, record["periodic_bound_factor"].get<double>());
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
  long evaluations = 0, failed = 0;
  double core_seconds = 0;
  std::optional<json> best;

  void add(const json& r) {
    if (r.value("kind", "") != "evaluation") return;
    ++evaluations;
    core_seconds += r.value("core_seconds", 0.0);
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
            {"n_spheres", best["blueprint"]["n_spheres"]},
            {"centers", best["centers"]},
            {"sphere_radius", best["sphere_radius"]},
            {"descriptors", best["descriptors"]},
            {"generation", best["generation"]},
            {"evaluation", best["evaluation"]}};
  const auto s = optimizer.summary();
  const std::vector<double> mean(s.mean.data(), s.mean.data() + s.mean.size());
  j["optimizer_mean_angles"] = mean;
  j["optimizer_mean_descriptors"] =
      io::descriptors_to_json(geometry::describe(geometry::build_cluster(geometry::Blueprint::from_angles(mean), 0.5)));
  j["note"] = objective.dem ? "With a noisy fitness the best single evaluation is optimistically biased; "
                              "optimizer_mean_angles is the search distribution's centre."
                            : "";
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
  if (!o.dem)
    if (auto v = geometry::known_optimum(o.geometric, config.n_spheres)) known = o.maximise ? -*v : *v;
  io::write_json(dir / "campaign.json", {{"name", config.name},
                                         {"known_optimum", known},
                                         {"objective", o.name},
                                         {"quantity", o.quantity},
                                         {"quantity_label", o.quantity_label},
                                         {"display_scale", o.display_scale},
                                         {"sense", o.maximise ? "maximise" : "minimise"},
                                         {"n_spheres", config.n_spheres}});
  io::write_json(dir / "checkpoint.json",
                 {{"format", kCheckpointFormat}, {"generation", 1}, {"optimizer", optimizer->state()}});
  append_log(dir, "created campaign '" + config.name + "' (" + o.name + ", n = " + std::to_string(config.n_spheres) + ")");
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

CampaignSummary Campaign::run(BatchEvaluator& evaluator, const Fitness& fitness, const CampaignCallbacks& callbacks) {
  const auto wall0 = std::chrono::steady_clock::now();
  const Objective objective = config_.objective();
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
      line << (objective.dem ? " MPa" : "");
    }
    if (stats.failed) line << "  failed " << stats.failed;
    if (evaluated_now > 0) line << "  " << format_duration(p.seconds_per_evaluation) << "/eval";
    if (p.eta_seconds >= 0) line << "  ETA " << format_duration(p.eta_seconds);
    p.line = line.str();
    return p;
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
    const int replicates = config_.fitness.replicates;
    std::vector<Task> pending;
    std::map<int, std::vector<json>> finished;  // candidate -> replicate records
    for (int c = 0; c < static_cast<int>(xs.size()); ++c) {
      const std::vector<double> x(xs[c].data(), xs[c].data() + xs[c].size());
      for (int r = 0; r < replicates; ++r) {
        Task task{replicate_id(generation, c, r), static_cast<int>(generation), c, r, x,
                  replicate_seed(config_, generation, c, r)};
        if (const json* done = ledger.find(task.id)) {
          if ((*done)["x"].get<std::vector<double>>() != x)
            throw std::logic_error("ledger entry " + task.id + " was evaluated at another point than the checkpoint "
                                   "asks for: the ledger does not belong to this checkpoint");
          finished[c].push_back(*done);
        } else {
          pending.push_back(std::move(task));
        }
      }
    }
    long sequence = stats.evaluations;
    auto finalize = [&](int c) {
      const std::string id = candidate_id(generation, c);
      if (ledger.find(id)) return;
      const json record = finalize_candidate(config_, objective, generation, c, xs[c], finished[c], ++sequence);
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
    std::map<std::string, const Task*> by_id;
    for (const auto& t : pending) by_id[t.id] = &t;
    evaluator.evaluate(pending, fitness, [&](const TaskResult& result) {
      const Task& task = *by_id.at(result.id);
      const json record = replicate_record(task, result);
      ledger.append(record);
      finished[task.candidate].push_back(record);
      if (static_cast<int>(finished[task.candidate].size()) == replicates) {
        ++evaluated_now;
        finalize(task.candidate);
      }
    });
    std::vector<double> f;
    for (int c = 0; c < static_cast<int>(xs.size()); ++c) {
      finalize(c);  // candidates whose replicates all came from the ledger
      f.push_back(told_fitness(*ledger.find(candidate_id(generation, c))));
    }
    optimizer->tell(xs, f);
    ++generation;
    ledger.sync();  // the checkpoint never runs ahead of the ledger on disk
    io::write_json(dir_ / "checkpoint.json",
                   {{"format", kCheckpointFormat}, {"generation", generation}, {"optimizer", optimizer->state()}});

    if (stats.best) write_best(dir_, config_, *stats.best, *optimizer);
    if (config_.outputs.shapes) {
      const json* gen_best = nullptr;
      for (int c = 0; c < static_cast<int>(xs.size()); ++c) {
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

  summary.termination = termination;
  summary.generations = generation - 1;
  summary.evaluations = stats.evaluations;
  summary.evaluated_now = evaluated_now;
  summary.failed = stats.failed;
  summary.core_hours = stats.core_seconds / 3600.0;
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
