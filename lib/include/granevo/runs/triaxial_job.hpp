#pragma once
/// A triaxial test as a job of the run service: the spec (particle, complete protocol, engine
/// seed, run folder, time limit) travels as JSON to whichever thread or MPI rank runs it, and
/// the one executor every service uses calls dem::run_triaxial in an isolated worker process.
/// The run's identity - protocol, particle and engine seed, not where or how it runs - is its
/// id in the run ledger, so a run is never repeated. Built with the DEM module only.
///   TriaxialRun run{particle, protocol, seed, out / "runs" / "seed_7"};
///   std::vector<JobResult> r = service.run({run.job("tri seed 7")}, TriaxialExecutor());
///   dem::TriaxialResult t = triaxial_result(r[0]);
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "granevo/dem/particle.hpp"
#include "granevo/dem/protocol.hpp"
#include "granevo/dem/triaxial.hpp"
#include "granevo/runs/scheduler.hpp"

namespace granevo::runs {

struct TriaxialRun {
  dem::Particle particle;
  dem::TriaxialProtocol protocol;
  std::uint64_t seed = 0;               ///< engine seed (seeds.hpp derives it)
  std::filesystem::path run_dir;        ///< deck, log, curve, result.json
  double timeout_s = 0.0;               ///< wall clock; 0: none
  std::filesystem::path worker;         ///< granevo-dem-worker; empty: dem's default search
  bool keep_files = true;               ///< false: remove run_dir after a successful run

  /// Protocol, particle and seed as one text: equal texts are the same run.
  [[nodiscard]] std::string identity() const;
  /// identity_hash(identity()): the run's id in a ledger.
  [[nodiscard]] std::string id() const;
  [[nodiscard]] nlohmann::json to_json() const;
  /// Throws InputError naming the key under `where`.
  [[nodiscard]] static TriaxialRun from_json(const nlohmann::json& j, const std::string& where = "triaxial job");
  /// The job: id(), the label, the spec to_json() (and the predicted cost, if known).
  [[nodiscard]] Job job(std::string label, double predicted_core_seconds = 0.0) const;
};

/// The particle as text: sphere radius and centres to 17 digits (identity of a shape).
[[nodiscard]] std::string particle_key(const dem::Particle& particle);

/// Runs the test in an isolated LIGGGHTS worker (dem::run_triaxial). Never throws: input the
/// DEM module refuses is a failed result whose message starts with "invalid input: ".
[[nodiscard]] dem::TriaxialResult execute(const TriaxialRun& run);

/// The executor of TriaxialRun jobs: value = the dem::TriaxialResult as JSON with its curve.
class TriaxialExecutor : public Executor {
public:
  [[nodiscard]] JobResult execute(const Job& job) const override;
};

/// The dem::TriaxialResult a TriaxialExecutor job gave (a failed result with the job's
/// message if it holds none).
[[nodiscard]] dem::TriaxialResult triaxial_result(const JobResult& result);

/// Why a run failed, as far as what to do next is concerned.
enum class FailureKind {
  None,     ///< it did not fail
  Packing,  ///< the packing of this seed was bad: no consolidation, interlocked clumps, platens that disagree (another seed may work)
  Input,    ///< the deck or the input is wrong (every seed fails the same way)
  Engine,   ///< anything else: a LIGGGHTS error, a crash, a timeout
};
[[nodiscard]] FailureKind classify_failure(const std::string& message);
[[nodiscard]] std::string to_string(FailureKind kind);

}  // namespace granevo::runs
