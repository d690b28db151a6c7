#include "granevo/runs/cost_model.hpp"
#include "granevo/dem/deck.hpp"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <functional>
#include <queue>

#include "granevo/error.hpp"
#include "granevo/io/files.hpp"
#include "granevo/runs/triaxial_job.hpp"
#include "granevo/seeds.hpp"

namespace granevo::runs {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

double load_average() {
  std::ifstream in("/proc/loadavg");
  double l = -1.0;
  in >> l;
  return l;
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

long long stage_steps(const dem::TriaxialResult& r, const std::string& name) {
  long long n = 0;
  for (const auto& s : r.stages)
    if (s.name == name) n += s.steps;
  return n;
}

std::string kind_key(const dem::Particle& particle, const dem::TriaxialProtocol& p) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "|p%.0f|n%d|f%.3g", p.loading.confining_pressure_Pa, p.particles.count,
                p.packing.friction.value_or(p.contact.friction));
  return particle_key(particle) + buf;
}

}  // namespace

json MachineFigures::to_json() const {
  return {{"version", kVersion},
          {"host", host},
          {"cpu_model", cpu_model},
          {"microseconds_per_sphere_step", microseconds_per_sphere_step},
          {"microseconds_per_step", microseconds_per_step},
          {"fixed_core_seconds", fixed_core_seconds},
          {"source", source},
          {"measured_at", measured_at},
          {"load_before", load_before},
          {"load_after", load_after},
          {"details", details}};
}

MachineFigures MachineFigures::from_json(const json& j) {
  MachineFigures m;
  m.host = j.value("host", "");
  m.cpu_model = j.value("cpu_model", "");
  m.microseconds_per_sphere_step = j.value("microseconds_per_sphere_step", m.microseconds_per_sphere_step);
  m.microseconds_per_step = j.value("microseconds_per_step", m.microseconds_per_step);
  m.fixed_core_seconds = j.value("fixed_core_seconds", m.fixed_core_seconds);
  m.source = j.value("source", "default");
  m.measured_at = j.value("measured_at", "");
  m.load_before = j.value("load_before", -1.0);
  m.load_after = j.value("load_after", -1.0);
  m.details = j.value("details", json::object());
  return m;
}

std::pair<std::string, std::string> machine_identity() {
  char host[256] = {0};
  if (::gethostname(host, sizeof host - 1) != 0) std::snprintf(host, sizeof host, "unknown");
  std::string cpu = "unknown";
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("model name", 0) == 0) {
      const auto colon = line.find(':');
      if (colon != std::string::npos) cpu = line.substr(line.find_first_not_of(' ', colon + 1));
      break;
    }
  return {host, cpu};
}

fs::path machine_cache_path() {
  fs::path base;
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) base = x;
  else if (const char* h = std::getenv("HOME"); h && *h) base = fs::path(h) / ".cache";
  else base = fs::temp_directory_path();
  const auto [host, cpu] = machine_identity();
  char hash[17];
  std::snprintf(hash, sizeof hash, "%08llx", static_cast<unsigned long long>(seeds::fnv1a(cpu) & 0xffffffffULL));
  std::string safe = host;
  for (auto& c : safe)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '.')) c = '_';
  return base / "granevo" / ("machine-" + safe + "-" + hash + ".json");
}

MachineFigures measure_machine(const fs::path& work_dir) {
  MachineFigures m;
  std::tie(m.host, m.cpu_model) = machine_identity();
  m.load_before = load_average();
  // Two packing sizes; per stage, (spheres, core time per step) points: the intercept is the
  // cost per step of walls and servos, the slope the cost per sphere-step.
  json runs = json::array();
  struct Point {
    double spheres, us_per_step, weight;
  };
  std::vector<Point> points;
  std::vector<std::pair<double, dem::TriaxialResult>> results;
  for (int count : {80, 240}) {
    dem::TriaxialProtocol p;
    p.particles.count = count;
    p.loading.final_strain = 0.01;
    TriaxialRun run{dem::Particle::from_shape("tri"), p, 1, work_dir / ("tri_" + std::to_string(count)), 0.0, {}, false};
    const dem::TriaxialResult r = execute(run);
    if (!r.ok()) throw std::runtime_error("the machine calibration run (" + std::to_string(count) + " trimers) failed: " + r.message);
    json stages = json::object();
    for (const auto& st : r.stages) {
      stages[st.name] = {{"steps", st.steps}, {"core_seconds", st.core_seconds}};
      if ((st.name == "grow" || st.name == "consolidate" || st.name == "shear") && st.steps > 0)
        points.push_back({static_cast<double>(r.spheres), 1e6 * st.core_seconds / static_cast<double>(st.steps),
                          static_cast<double>(st.steps)});
    }
    runs.push_back({{"clumps", count}, {"spheres", r.spheres}, {"steps", r.steps}, {"core_seconds", r.core_seconds},
                    {"wall_seconds", r.wall_seconds}, {"stages", stages}});
    results.emplace_back(static_cast<double>(r.spheres), r);
  }
  // Weighted least squares: us_per_step = a + b spheres.
  double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (const auto& p : points) {
    sw += p.weight;
    sx += p.weight * p.spheres;
    sy += p.weight * p.us_per_step;
    sxx += p.weight * p.spheres * p.spheres;
    sxy += p.weight * p.spheres * p.us_per_step;
  }
  const double det = sw * sxx - sx * sx;
  double b = det > 0 ? (sw * sxy - sx * sy) / det : 0.0;
  double a = sw > 0 ? (sy - b * sx) / sw : 0.0;
  if (!(b > 0) || a < 0) {  // a noisy pair (load): no per-step part
    a = 0.0;
    b = sxx > 0 ? sxy / sxx : 0.3;
  }
  m.microseconds_per_step = a;
  m.microseconds_per_sphere_step = b;
  double fixed = 0.0;
  for (const auto& [spheres, r] : results) {
    double staged = 0.0;
    for (const auto& st : r.stages)
      if (st.name == "grow" || st.name == "consolidate" || st.name == "shear")
        staged += 1e-6 * static_cast<double>(st.steps) * (a + b * spheres);
    fixed += std::max(0.0, r.core_seconds - staged) / static_cast<double>(results.size());
  }
  m.fixed_core_seconds = fixed;
  m.source = "measured";
  m.measured_at = utc_now();
  m.load_after = load_average();
  m.details = {{"runs", runs},
               {"protocol", "TriaxialProtocol defaults to 1 % strain, triangle trimers, seed 1"},
               {"fit", "core seconds per step of growth, consolidation and compression = a + b spheres (weighted by steps)"}};
  std::error_code ec;
  fs::remove_all(work_dir, ec);
  return m;
}

MachineFigures machine_figures(bool measure_if_missing, bool refresh) {
  const fs::path cache = machine_cache_path();
  if (!refresh && fs::is_regular_file(cache)) {
    try {
      const json j = io::read_json(cache);
      if (j.value("version", 1) == MachineFigures::kVersion) return MachineFigures::from_json(j);
    } catch (const std::exception&) {  // a damaged cache: measure again or use the defaults
    }
  }
  if (!measure_if_missing && !refresh) {
    MachineFigures m;
    std::tie(m.host, m.cpu_model) = machine_identity();
    return m;
  }
  const MachineFigures m = measure_machine(fs::temp_directory_path() / ("granevo_machine_" + std::to_string(::getpid())));
  fs::create_directories(cache.parent_path());
  io::write_json(cache, m.to_json());
  return m;
}

json CostPrediction::to_json() const {
  return {{"runs", runs}, {"core_seconds", core_seconds}, {"core_hours", core_hours()}, {"wall_seconds", wall_seconds},
          {"wall_hours", wall_hours()}};
}

CostModel::CostModel(MachineFigures machine) : machine_(std::move(machine)) {}

double CostModel::consolidation_time(const dem::Particle& particle, const dem::TriaxialProtocol& protocol) const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (const auto it = consolidation_by_kind_.find(kind_key(particle, protocol)); it != consolidation_by_kind_.end())
    return it->second.sum / static_cast<double>(it->second.n);
  if (consolidation_all_.n > 0) return consolidation_all_.sum / static_cast<double>(consolidation_all_.n);
  return kPriorConsolidationTime_s;
}

StepEstimate CostModel::steps(const dem::Particle& particle, const dem::TriaxialProtocol& p) const {
  StepEstimate s;
  const double dt = p.timestep();
  s.grow = p.packing.growth_steps;
  s.consolidate = consolidation_time(particle, p) / dt;
  if (p.loading.stop_after == "packing") return s;  // a packing-only run: no compression
  // Strain travelled: the final strain, half the ramp, and each unload-reload cycle twice.
  double strain = p.loading.final_strain + 0.5 * p.loading.ramp_strain;
  for (const auto& c : p.loading.unload_reload.schedule())
    if (c.at_strain < p.loading.final_strain) strain += 2.0 * c.amplitude;
  // The platen speed by the rate rule, over the expected consolidated sample height.
  double h0 = p.loading.reference_height_m;
  try {
    h0 = dem::design_cell(p, particle).final_height_m;
  } catch (const std::exception&) {  // a cell the engine would refuse: the reference height
  }
  const double rate = h0 > 0.0 ? p.platen_speed_m_per_s(h0) / h0 : p.loading.strain_rate_per_s;
  s.shear = strain / (rate * dt);
  return s;
}

double CostModel::raw_core_seconds(double spheres, const StepEstimate& steps) const {
  return machine_.fixed_core_seconds +
         1e-6 * steps.total() * (machine_.microseconds_per_step + machine_.microseconds_per_sphere_step * spheres);
}

CostPrediction CostModel::predict(const dem::Particle& particle, const dem::TriaxialProtocol& protocol) const {
  const double spheres = static_cast<double>(particle.spheres()) * protocol.particles.count;
  CostPrediction c;
  c.runs = 1;
  c.core_seconds = raw_core_seconds(spheres, steps(particle, protocol)) * correction();
  c.wall_seconds = c.core_seconds;
  return c;
}

double CostModel::schedule_wall_seconds(const std::vector<double>& core_seconds, int concurrency) {
  std::priority_queue<double, std::vector<double>, std::greater<>> free_at;
  for (int i = 0; i < std::max(1, concurrency); ++i) free_at.push(0.0);
  double wall = 0.0;
  for (double c : core_seconds) {
    const double start = free_at.top();
    free_at.pop();
    const double end = start + std::max(0.0, c);
    wall = std::max(wall, end);
    free_at.push(end);
  }
  return wall;
}

CostPrediction CostModel::predict(const std::vector<std::pair<dem::Particle, dem::TriaxialProtocol>>& runs,
                                  int concurrency) const {
  CostPrediction total;
  std::vector<double> each;
  for (const auto& [particle, protocol] : runs) {
    const CostPrediction c = predict(particle, protocol);
    each.push_back(c.core_seconds);
    total.core_seconds += c.core_seconds;
    ++total.runs;
  }
  total.wall_seconds = schedule_wall_seconds(each, concurrency);
  return total;
}

void CostModel::observe(const dem::Particle& particle, const dem::TriaxialProtocol& protocol, const dem::TriaxialResult& r) {
  if (r.stages.empty() || !(r.core_seconds > 0)) return;  // refused before LIGGGHTS ran, or no record of its stages
  const double dt = protocol.timestep();
  StepEstimate seen;
  seen.grow = static_cast<double>(stage_steps(r, "grow"));
  seen.consolidate = static_cast<double>(stage_steps(r, "consolidate"));
  seen.shear = static_cast<double>(stage_steps(r, "shear"));
  const double from_steps = raw_core_seconds(static_cast<double>(particle.spheres()) * protocol.particles.count, seen);
  std::lock_guard<std::mutex> lock(mutex_);
  if (r.ok() && seen.consolidate > 0) {
    const double t = seen.consolidate * dt;
    auto& k = consolidation_by_kind_[kind_key(particle, protocol)];
    k.sum += t;
    ++k.n;
    consolidation_all_.sum += t;
    ++consolidation_all_.n;
  }
  if (from_steps > 0) {
    log_ratio_.sum += std::log(r.core_seconds / from_steps);
    ++log_ratio_.n;
  }
}

double CostModel::correction() const {
  std::lock_guard<std::mutex> lock(mutex_);
  // Shrunk towards 1 while few runs were seen (two pseudo-observations at ratio 1).
  return std::exp(log_ratio_.sum / static_cast<double>(log_ratio_.n + 2));
}

long CostModel::observations() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return log_ratio_.n;
}

json CostModel::to_json() const {
  const double corr = correction();
  std::lock_guard<std::mutex> lock(mutex_);
  return {{"machine", machine_.to_json()},
          {"correction", corr},
          {"observations", log_ratio_.n},
          {"consolidation_time_s",
           consolidation_all_.n > 0 ? json(consolidation_all_.sum / static_cast<double>(consolidation_all_.n))
                                    : json(kPriorConsolidationTime_s)},
          {"consolidation_kinds", consolidation_by_kind_.size()}};
}

}  // namespace granevo::runs
