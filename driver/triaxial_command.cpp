// `granevo triaxial`: the DEM triaxial test of one particle shape, with replicate packings.
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "commands.hpp"
#include "granevo/dem/triaxial.hpp"
#include "granevo/error.hpp"
#include "granevo/geometry/shapes.hpp"
#include "granevo/io/cluster_io.hpp"
#include "granevo/io/files.hpp"

namespace granevo::driver {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct TriaxialArgs {
  std::string shape, angles, centers, protocol_file, template_file, estimator;
  std::string out = "triaxial_out";
  int particles = 0;
  int seeds = 1;
  std::uint64_t seed = 1;
  double confining_pressure = 0.0;
  double timeout = 0.0;
  bool in_process = false;
  bool fresh_worker = false;
  bool json = false;
  bool no_plot = false;
  bool independent_seeds = false;
  bool fitness = false;
  std::vector<std::string> sets;
};

// --set a.b.c=value: value is parsed as JSON if it can be, else taken as a string.
void apply_set(json& j, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw InputError("--set", "must look like key.path=value", "'" + assignment + "'");
  const std::string key = assignment.substr(0, eq), text = assignment.substr(eq + 1);
  json value;
  try {
    value = json::parse(text);
  } catch (const json::parse_error&) {
    value = text;
  }
  json* node = &j;
  std::stringstream path(key);
  std::string part;
  std::vector<std::string> parts;
  while (std::getline(path, part, '.')) parts.push_back(part);
  for (std::size_t i = 0; i + 1 < parts.size(); ++i) {
    if (!node->is_object()) throw InputError("--set " + key, "names a value inside a non-object", node->dump());
    node = &(*node)[parts[i]];
  }
  (*node)[parts.back()] = value;
}

dem::Particle make_particle(const TriaxialArgs& a) {
  const int given = !a.shape.empty() + !a.angles.empty() + !a.centers.empty();
  if (given != 1)
    throw InputError("--shape/--angles/--centers", "give exactly one of them", std::to_string(given) + " given");
  if (!a.shape.empty()) return dem::Particle::from_shape(a.shape);
  if (!a.angles.empty())
    return dem::Particle::from_blueprint(geometry::Blueprint::from_angles(io::parse_number_list(a.angles, "--angles")));
  return dem::Particle(io::cluster_from_json(io::read_json(a.centers), "--centers"));
}

dem::TriaxialProtocol make_protocol(const TriaxialArgs& a) {
  json j = a.protocol_file.empty() ? json::object() : io::read_json(a.protocol_file);
  if (a.fitness) {
    // The fitness protocol's settings under anything the user gives explicitly.
    json base = dem::TriaxialProtocol::fitness().to_json();
    base.merge_patch(j);
    j = base;
  }
  if (a.particles > 0) j["particles"]["count"] = a.particles;
  if (a.confining_pressure > 0) j["loading"]["confining_pressure_Pa"] = a.confining_pressure;
  if (!a.template_file.empty()) j["deck"]["template_path"] = fs::absolute(a.template_file).string();
  if (!a.estimator.empty()) j["analysis"]["estimator"] = a.estimator;
  for (const auto& s : a.sets) apply_set(j, s);
  return dem::TriaxialProtocol::from_json(j, a.protocol_file.empty() ? "protocol" : a.protocol_file);
}

fs::path plot_script() {
  std::vector<fs::path> candidates;
  if (const char* env = std::getenv("GRANEVO_PLOT_SCRIPT")) candidates.emplace_back(env);
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) candidates.push_back(self.parent_path().parent_path() / "share/granevo/scripts/plot_stress_strain.py");
  candidates.emplace_back(std::string(GRANEVO_SOURCE_DIR) + "/scripts/plot_stress_strain.py");
  for (const auto& c : candidates)
    if (fs::exists(c)) return c;
  return {};
}

class ProgressLine {
public:
  explicit ProgressLine(bool quiet) : tty_(!quiet && ::isatty(2)), quiet_(quiet) {}
  void show(int replicate, int replicates, const dem::Progress& p) {
    if (quiet_) return;
    std::ostringstream line;
    line << "[seed " << replicate << "/" << replicates << "] " << p.stage;
    if (p.stage == "shear") line << ": strain " << std::fixed << std::setprecision(4) << p.strain;
    line << " (" << std::lround(100 * p.fraction) << " %)";
    if (!p.detail.empty() && p.stage != "shear") line << " " << p.detail;
    const std::string text = line.str();
    if (tty_) {
      std::cerr << "\r" << text << std::string(last_ > text.size() ? last_ - text.size() : 0, ' ') << std::flush;
      last_ = text.size();
    } else if (p.stage != last_stage_ || p.fraction >= next_report_) {
      std::cerr << text << '\n';
      next_report_ = p.stage != last_stage_ ? 0.25 : next_report_ + 0.25;
      last_stage_ = p.stage;
    }
  }
  void done() {
    if (tty_ && last_) std::cerr << '\n';
    last_ = 0;
    last_stage_.clear();
  }

private:
  bool tty_, quiet_;
  std::size_t last_ = 0;
  std::string last_stage_;
  double next_report_ = 0.25;
};

void copy_if_exists(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  if (fs::exists(from)) fs::copy_file(from, to, fs::copy_options::overwrite_existing, ec);
}

int run_triaxial_command(const TriaxialArgs& a) {
  if (a.seeds < 1) throw InputError("--seeds", "must be >= 1", std::to_string(a.seeds));
  const dem::Particle particle = make_particle(a);
  const dem::TriaxialProtocol protocol = make_protocol(a);
  const fs::path out = a.out;
  fs::create_directories(out);
  io::write_json(out / "protocol.json", protocol.to_json());
  io::write_json(out / "particle.json", io::cluster_to_json(particle.cluster));

  ProgressLine progress(a.json);
  dem::RunOptions run;
  run.isolated = !a.in_process;
  run.reuse_worker = !a.fresh_worker;
  run.timeout_s = a.timeout;
  const auto seeds = dem::replicate_seeds(a.seed, a.seeds);
  json result;
  std::vector<fs::path> run_dirs;
  bool ok = false;
  if (a.seeds == 1) {
    run.run_dir = out;
    run.on_progress = [&](const dem::Progress& p) { progress.show(1, 1, p); };
    const dem::TriaxialResult r = dem::run_triaxial(particle, protocol, seeds[0], run);
    progress.done();
    result = r.to_json(false);
    result["youngs_modulus_stderr_Pa"] = nullptr;
    ok = r.ok();
    run_dirs.push_back(out);
  } else {
    dem::ReplicateOptions rep;
    rep.run = run;
    rep.run.run_dir = out;
    rep.common_random_numbers = !a.independent_seeds;
    int index = 0;
    rep.run.on_progress = [&](const dem::Progress& p) {
      if (p.stage == "insert" && p.fraction >= 1.0 && index < a.seeds) ++index;
      progress.show(std::max(1, index), a.seeds, p);
    };
    const dem::ModulusEstimate e = dem::evaluate_modulus(particle, protocol, seeds, rep);
    progress.done();
    result = e.to_json(false);
    double cp = 0;
    int n = 0;
    for (const auto& r : e.runs)
      if (r.ok()) cp += r.confining_pressure_measured_Pa, ++n;
    result["confining_pressure_measured_Pa"] = n ? json(cp / n) : json(nullptr);
    result["estimator"] = dem::to_string(protocol.analysis.estimator);
    ok = e.ok();
    for (const auto& r : e.runs) run_dirs.emplace_back(r.run_dir);
    // The first replicate's files stand for the set at the top level.
    for (const char* f : {"deck", "log", "stress_strain.csv", "packing.vtk"}) copy_if_exists(run_dirs.front() / f, out / f);
  }
  io::write_json(out / "result.json", result);

  if (!a.no_plot && !protocol.loading.packing_only()) {
    const fs::path script = plot_script();
    if (script.empty()) {
      std::cerr << "granevo: warning: plot script not found (set GRANEVO_PLOT_SCRIPT); no PNG written\n";
    } else {
      std::string command = "/usr/bin/python3 '" + script.string() + "' --out '" + (out / "stress_strain.png").string() +
                            "' --confining-pressure " + std::to_string(protocol.loading.confining_pressure_Pa) +
                            " --window " + std::to_string(protocol.analysis.window_strain);
      for (const auto& d : run_dirs)
        if (fs::exists(d / "stress_strain.csv")) command += " '" + (d / "stress_strain.csv").string() + "'";
      command += " >/dev/null 2>" + (out / "plot.stderr").string();
      if (std::system(command.c_str()) != 0)
        std::cerr << "granevo: warning: plotting failed (see " << (out / "plot.stderr").string() << ")\n";
    }
  }

  if (a.json) {
    std::cout << result.dump(2) << '\n';
  } else {
    std::cout << "status: " << result.value("status", "failed") << '\n';
    if (!ok) std::cout << "message: " << result.value("message", "") << '\n';
    auto show = [&](const char* key, const char* label, double scale, const char* unit) {
      if (result.contains(key) && result[key].is_number())
        std::cout << label << result[key].get<double>() * scale << unit << '\n';
    };
    show("youngs_modulus_Pa", "youngs_modulus:      ", 1e-6, " MPa");
    show("youngs_modulus_stderr_Pa", "standard error:      ", 1e-6, " MPa");
    show("confining_pressure_measured_Pa", "confining pressure:  ", 1e-3, " kPa (measured)");
    show("packing_fraction", "packing fraction:    ", 1, "");
    show("core_seconds", "core seconds:        ", 1, " s");
    std::cout << "outputs in " << out.string()
              << (protocol.loading.packing_only() ? " (result.json, deck, log, packing.vtk)\n"
                                                  : " (result.json, stress_strain.csv, deck, log, packing.vtk, stress_strain.png)\n");
  }
  return ok ? 0 : 1;
}

}  // namespace

void add_triaxial_command(CLI::App& app) {
  auto a = std::make_shared<TriaxialArgs>();
  CLI::App* cmd = app.add_subcommand("triaxial", "Run the DEM triaxial test of a particle shape (LIGGGHTS); report its Young's modulus");
  cmd->add_option("--shape", a->shape, "A named shape: sphere, dimer, rod3, tri, tetra, rodN, trimer:DEG");
  cmd->add_option("--angles", a->angles, "Blueprint angles theta1,phi1,... in rad (--angles=-1,0 for a leading minus)");
  cmd->add_option("--centers", a->centers, "A JSON file {\"sphere_radius\": r, \"centers\": [[x,y,z],...]}");
  cmd->add_option("--particles", a->particles, "Clumps in the packing (default: the protocol's, 300)");
  cmd->add_option("--seeds", a->seeds, "Replicate packings to average (default 1)");
  cmd->add_option("--seed", a->seed, "First packing seed (default 1; replicates use seed, seed+1, ...)");
  cmd->add_flag("--independent-seeds", a->independent_seeds,
                "Mix the seeds with the shape instead of using common random numbers");
  cmd->add_option("--confining-pressure", a->confining_pressure, "Confining stress in Pa (default 85000)");
  cmd->add_option("--protocol", a->protocol_file, "A protocol JSON (partial; defaults fill the rest)");
  cmd->add_flag("--fitness", a->fitness, "Use the fitness protocol (compress to 0.3 % only, as campaigns do)");
  cmd->add_option("--set", a->sets, "Override a protocol setting: key.path=value (repeatable)");
  cmd->add_option("--estimator", a->estimator, "Default modulus estimator: small-strain-slope (0-0.1 %), initial-slope (0-0.25 %), secant, hyperbolic, unload-reload");
  cmd->add_option("--template", a->template_file, "Your own deck template (see liggghts_templates/triaxial.in.template)");
  cmd->add_option("--out", a->out, "Output folder (default triaxial_out)");
  cmd->add_option("--timeout", a->timeout, "Wall-clock limit per packing in s (default none)");
  cmd->add_flag("--in-process", a->in_process, "Run LIGGGHTS in this process (a deck error then ends granevo)");
  cmd->add_flag("--fresh-worker", a->fresh_worker,
                "Start one worker process per packing instead of reusing one for all (--seeds)");
  cmd->add_flag("--json", a->json, "Print result.json instead of a summary (no progress display)");
  cmd->add_flag("--no-plot", a->no_plot, "Do not write stress_strain.png");
  cmd->callback([a] {
    const int code = run_triaxial_command(*a);
    if (code != 0) throw CLI::RuntimeError(code);
  });
}

}  // namespace granevo::driver
