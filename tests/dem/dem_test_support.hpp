#pragma once
// Helpers for the [dem] tests: small, quick protocols and fresh run folders.
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <string>

#include "granevo/dem/triaxial.hpp"

namespace granevo::testing {

/// A run folder under the build tree, emptied.
inline std::filesystem::path dem_run_dir(const std::string& name) {
  const auto dir = std::filesystem::path(GRANEVO_BINARY_DIR) / "test_runs" / "dem" / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

/// The default protocol on a small packing, compressed only `final_strain` (enough for the
/// modulus window) so a test takes seconds.
inline dem::TriaxialProtocol quick_protocol(int clumps, double final_strain = 0.003) {
  dem::TriaxialProtocol p;
  p.particles.count = clumps;
  p.loading.final_strain = final_strain;
  p.analysis.window_strain = std::min(p.analysis.window_strain, final_strain);
  p.analysis.small_strain_window = std::min(p.analysis.small_strain_window, final_strain);
  p.analysis.hyperbolic_max_strain = final_strain;
  return p;
}

/// Resident set size of this process in bytes.
inline long resident_bytes() {
  long pages = 0, resident = 0;
  FILE* f = std::fopen("/proc/self/statm", "r");
  if (f) {
    if (std::fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = 0;
    std::fclose(f);
  }
  return resident * ::sysconf(_SC_PAGESIZE);
}

}  // namespace granevo::testing
