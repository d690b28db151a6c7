#pragma once
// Sentence helpers shared by the calibration sources (verdicts, reports, input errors).

#include <cstdio>
#include <string>
#include <vector>

namespace granevo::calibration::detail {

/// One number through a printf format, e.g. fmt("%.3g", 0.1234) == "0.123".
inline std::string fmt(const char* format, double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, format, value);
  return buffer;
}

/// "a, b, c" (or with another separator).
inline std::string join(const std::vector<std::string>& items, const std::string& sep = ", ") {
  std::string out;
  for (const auto& s : items) out += (out.empty() ? "" : sep) + s;
  return out;
}

}  // namespace granevo::calibration::detail
