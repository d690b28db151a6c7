#pragma once
// An empty scratch folder for a test, under the system's temporary directory.
//   const fs::path dir = granevo::testing::scratch_dir("granevo_prep_dem_", "match");
#include <filesystem>
#include <string>

namespace granevo::testing {

inline std::filesystem::path scratch_dir(const std::string& prefix, const std::string& name) {
  const std::filesystem::path p = std::filesystem::temp_directory_path() / (prefix + name);
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p;
}

}  // namespace granevo::testing
