#pragma once
/// The seam around the DEM engine: a LIGGGHTS instance driven by commands, read through its
/// fixes, computes and variables. Exactly one translation unit (liggghts_engine.cpp) sees
/// LIGGGHTS' library.h and MPI; everything else uses this interface.
///   auto engine = open_liggghts({.log_path = dir / "log"});
///   engine->command("units si");
///   double fz = engine->fix_vector("top", 2).value();
/// LIGGGHTS ends the process (exit or MPI_Abort) on any input error: run untrusted decks in
/// a worker process (run_triaxial's isolated mode).
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace granevo::dem {

class Engine {
public:
  virtual ~Engine() = default;
  /// Executes one LIGGGHTS command.
  virtual void command(const std::string& line) = 0;
  /// Component `index` (0-based) of a fix's global vector; nullopt if there is no such fix.
  [[nodiscard]] virtual std::optional<double> fix_vector(const std::string& id, int index) = 0;
  /// A compute's global scalar; nullopt if there is no such compute (or it has no scalar).
  [[nodiscard]] virtual std::optional<double> compute_scalar(const std::string& id) = 0;
  /// An equal-style variable; nullopt if there is none.
  [[nodiscard]] virtual std::optional<double> variable(const std::string& name) = 0;
  [[nodiscard]] virtual long long atom_count() = 0;
  /// Radii of the (local) atoms, in atom order.
  [[nodiscard]] virtual std::vector<double> atom_radii() = 0;
  [[nodiscard]] virtual const std::filesystem::path& log_path() const = 0;
};

struct EngineOptions {
  std::filesystem::path log_path;   ///< LIGGGHTS' log (screen output goes to /dev/null)
  /// Pointer to the MPI_Comm to open the instance on; nullptr means MPI_COMM_SELF (one
  /// independent serial instance per rank). MPI is initialised on first use if needed.
  const void* communicator = nullptr;
};

/// Opens a LIGGGHTS instance.
[[nodiscard]] std::unique_ptr<Engine> open_liggghts(const EngineOptions& options);

/// Initialises what LIGGGHTS needs in this process (MPI, as a singleton if nobody did) ahead
/// of the first open_liggghts; a no-op after that.
void initialize_engine_runtime();

/// The first "ERROR..." line LIGGGHTS wrote to a log (with the line after it when LIGGGHTS
/// continues the message there), or "" if none.
[[nodiscard]] std::string engine_error_from_log(const std::filesystem::path& log_path);

}  // namespace granevo::dem
