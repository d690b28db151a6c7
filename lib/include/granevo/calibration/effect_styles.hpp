#pragma once
/// Which LIGGGHTS styles this build has, so that an effect naming a contact model the
/// installed LIGGGHTS lacks is refused when the library loads, not at run time. The table is
/// read from `liggghts -h` (the Debian `liggghts` executable links the same libliggghts.so that
/// granevo runs in process), once per process:
///   const LiggghtsStyles& s = installed_liggghts_styles();
///   if (s.available && !s.has("cohesion", "sjkr2")) ...
/// `GRANEVO_LIGGGHTS` names another executable; without one the checks are skipped (and
/// `granevo effects` says so).
#include <map>
#include <set>
#include <string>
#include <vector>

#include "granevo/calibration/effect.hpp"
#include "granevo/calibration/effect_fragment.hpp"

namespace granevo::calibration {

struct LiggghtsStyles {
  bool available = false;
  std::string source;   ///< the command read, or why no table is available
  std::string version;  ///< its first line ("LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0, ...)")
  /// By category: "normal", "tangential", "cohesion", "rolling", "surface" (the model
  /// families of pair gran and fix wall/gran), "pair", "fix", "compute", "atom", "region",
  /// "dump", "command", "integrate".
  std::map<std::string, std::set<std::string>> styles;

  [[nodiscard]] bool has(const std::string& category, const std::string& name) const;
  /// "a, b, c" (for messages).
  [[nodiscard]] std::string list(const std::string& category) const;
};

/// Parses the "Style options compiled with this executable" part of `liggghts -h`.
[[nodiscard]] LiggghtsStyles parse_liggghts_help(const std::string& text, const std::string& source = "liggghts -h");

/// The installed build's table (runs the executable once; thread-safe).
[[nodiscard]] const LiggghtsStyles& installed_liggghts_styles();

/// A LIGGGHTS model an effect's fragment names.
struct FragmentModel {
  std::string key;       ///< "#@set contact.cohesion_model" or "pair_style ... model"
  std::string category;  ///< "normal", "tangential", "cohesion", "rolling", "surface", "pair"
  std::string name;      ///< "washino/capillary/viscous"
  int line = 0;
};
/// Every literal model name of a fragment (values with placeholders are left out).
[[nodiscard]] std::vector<FragmentModel> fragment_models(const EffectFragment& fragment);

/// The contact models an effect's fragment names: `#@set contact.normal_model = "..."` (also
/// tangential, cohesion, rolling) with a literal value, and `model|tangential|cohesion|
/// rolling_friction|surface NAME` on `pair_style gran` / `fix ... wall/gran` lines of its hook
/// text. Each is checked against `styles`; a name the build lacks is a problem
/// "FILE:LINE: KEY: LIGGGHTS ... 'foo/bar' is not in this build (...: known)". Fix and compute
/// styles of hook text are not checked (an unknown one fails the run with LIGGGHTS' message).
void check_fragment_styles(const EffectFragment& fragment, const LiggghtsStyles& styles, std::vector<std::string>& problems);

}  // namespace granevo::calibration
