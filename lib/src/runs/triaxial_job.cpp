#include "granevo/runs/triaxial_job.hpp"

#include <cmath>
#include <cstdio>

#include "granevo/error.hpp"
#include "granevo/runs/run_service.hpp"

namespace granevo::runs {

namespace fs = std::filesystem;
using nlohmann::json;

std::string particle_key(const dem::Particle& p) {
  std::string s;
  char buf[80];
  std::snprintf(buf, sizeof buf, "r%.17g", p.cluster.sphere_radius);
  s += buf;
  for (const auto& c : p.cluster.centers) {
    std::snprintf(buf, sizeof buf, ";%.17g,%.17g,%.17g", c.x(), c.y(), c.z());
    s += buf;
  }
  return s;
}

std::string TriaxialRun::identity() const {
  return protocol.to_json().dump() + "|" + particle_key(particle) + "|seed " + std::to_string(seed);
}

std::string TriaxialRun::id() const { return identity_hash(identity()); }

json TriaxialRun::to_json() const {
  json centers = json::array();
  for (const auto& c : particle.cluster.centers) centers.push_back({c.x(), c.y(), c.z()});
  return {{"kind", "triaxial"},
          {"particle", {{"sphere_radius", particle.cluster.sphere_radius}, {"centers", centers}}},
          {"protocol", protocol.to_json()},
          {"seed", seed},
          {"run_dir", run_dir.string()},
          {"timeout_s", timeout_s},
          {"worker", worker.string()},
          {"keep_files", keep_files}};
}

TriaxialRun TriaxialRun::from_json(const json& j, const std::string& where) {
  TriaxialRun r;
  try {
    const auto& p = j.at("particle");
    geometry::Cluster c;
    c.sphere_radius = p.at("sphere_radius").get<double>();
    for (const auto& x : p.at("centers")) c.centers.emplace_back(x.at(0).get<double>(), x.at(1).get<double>(), x.at(2).get<double>());
    r.particle = dem::Particle(std::move(c));
    r.seed = j.at("seed").get<std::uint64_t>();
    r.run_dir = j.at("run_dir").get<std::string>();
    r.timeout_s = j.value("timeout_s", 0.0);
    r.worker = j.value("worker", std::string());
    r.keep_files = j.value("keep_files", true);
  } catch (const json::exception& e) {
    throw InputError(where + ": not a triaxial job (" + e.what() + ")");
  }
  r.protocol = dem::TriaxialProtocol::from_json(j.at("protocol"), where + ".protocol");
  return r;
}

Job TriaxialRun::job(std::string label, double predicted_core_seconds) const {
  Job j;
  j.id = id();
  j.label = std::move(label);
  j.spec = to_json();
  j.predicted_core_seconds = predicted_core_seconds;
  return j;
}

dem::TriaxialResult execute(const TriaxialRun& run) {
  dem::TriaxialResult r;
  r.seed = run.seed;
  r.run_dir = run.run_dir.string();
  try {
    dem::RunOptions o;
    o.run_dir = run.run_dir;
    o.isolated = true;
    o.timeout_s = run.timeout_s;
    o.worker = run.worker;
    r = dem::run_triaxial(run.particle, run.protocol, run.seed, o);
  } catch (const InputError& e) {
    r.status = "failed";
    r.message = std::string("invalid input: ") + e.what();
  } catch (const std::exception& e) {
    r.status = "failed";
    r.message = e.what();
  }
  if (r.ok() && !run.keep_files) {
    std::error_code ec;
    fs::remove_all(run.run_dir, ec);
  }
  return r;
}

JobResult TriaxialExecutor::execute(const Job& job) const {
  JobResult out;
  out.id = job.id;
  dem::TriaxialResult r;
  try {
    r = runs::execute(TriaxialRun::from_json(job.spec, "job " + job.label));
  } catch (const std::exception& e) {
    r.status = "failed";
    r.message = std::string("invalid input: ") + e.what();
  }
  out.ok = r.ok();
  out.message = r.message;
  out.core_seconds = std::isfinite(r.core_seconds) ? r.core_seconds : 0.0;
  out.wall_seconds = std::isfinite(r.wall_seconds) ? r.wall_seconds : 0.0;
  out.value = r.to_json(true);
  return out;
}

dem::TriaxialResult triaxial_result(const JobResult& result) {
  if (result.value.is_object() && result.value.contains("status")) return dem::TriaxialResult::from_json(result.value);
  dem::TriaxialResult r;
  r.status = result.ok ? "ok" : "failed";
  r.message = result.message;
  r.core_seconds = result.core_seconds;
  r.wall_seconds = result.wall_seconds;
  return r;
}

FailureKind classify_failure(const std::string& m) {
  if (m.empty()) return FailureKind::None;
  if (m.rfind("invalid input: ", 0) == 0) return FailureKind::Input;
  // The packing of this seed was bad; the engine already regenerated rejected packings
  // within the run (packing.max_attempts), so a new engine seed is the next thing to try.
  for (const char* packing : {"the confining stress was not reached", "no clean packing in", "the platen forces disagree",
                              "interlocked"})
    if (m.find(packing) != std::string::npos) return FailureKind::Packing;
  return FailureKind::Engine;
}

std::string to_string(FailureKind k) {
  switch (k) {
    case FailureKind::None: return "none";
    case FailureKind::Packing: return "packing";
    case FailureKind::Input: return "input";
    case FailureKind::Engine: return "engine";
  }
  return "engine";
}

}  // namespace granevo::runs
