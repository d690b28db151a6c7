#pragma once
// Internals shared by the triaxial runner, the worker-process isolation and the worker
// executable.
#include <filesystem>

#include "granevo/dem/triaxial.hpp"

namespace granevo::dem::detail {

/// The test in this process (LIGGGHTS may end the process on a deck error).
TriaxialResult run_in_process(const Particle& particle, const TriaxialProtocol& protocol, std::uint64_t seed,
                              const RunOptions& options);

/// The test in a worker process; a crash, LIGGGHTS error or timeout becomes status "failed"
/// with LIGGGHTS' error text from the log.
TriaxialResult run_isolated(const Particle& particle, const TriaxialProtocol& protocol, std::uint64_t seed,
                            const RunOptions& options);

/// RUN_DIR/result.json and RUN_DIR/stress_strain.csv.
void write_outputs(const TriaxialResult& result, const std::filesystem::path& run_dir);

/// The job a worker reads: {"particle": cluster, "protocol": ..., "seed": ..., "run_dir": ...,
/// "timeout_s": ...}.
nlohmann::json job_to_json(const Particle& particle, const TriaxialProtocol& protocol, std::uint64_t seed,
                           const RunOptions& options);

/// The worker's main: reads a job file, runs it in-process, writes RUN_DIR/result.json;
/// progress lines go to file descriptor `progress_fd` (-1: none). Returns the exit code.
int worker_main(const std::filesystem::path& job_file, int progress_fd);

/// The long-lived worker: reads jobs (one JSON line each) from the socket `fd` and runs them
/// one after the other, each in a fresh LIGGGHTS instance; writes progress ("P\t..."), and
/// "D\t<process CPU s>\t<resident bytes>\t<CPU s before the job>" when a job's
/// RUN_DIR/result.json is written, or "E\t<message>" if it threw. Returns 0 when the caller
/// closes the socket.
int worker_serve(int fd);

}  // namespace granevo::dem::detail
