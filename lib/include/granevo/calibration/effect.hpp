#pragma once
/// Named physical effects (rolling resistance, Hertzian contact, cohesion, ...) described in
/// JSON next to the deck fragment that switches them on, a model = base protocol + effects
/// with parameter values, and the parameter space an optimiser searches: every parameter
/// mapped to [0, 1] (linearly or logarithmically between its bounds), reported back in the
/// user's units.
///   EffectLibrary lib = EffectLibrary::load({share / "effects", user_folder});
///   ParameterSpace space({lib.get("rolling_resistance")});
///   auto values = space.from_normalised(x);   // CMA-ES works on x in [0, 1]^d
/// The JSON format is documented in docs/calibration.md.
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "granevo/error.hpp"

namespace granevo::calibration {

enum class ParameterScale { Linear, Log };

struct EffectParameter {
  std::string name;    ///< letters, digits, '_', a lower-case first letter (a deck placeholder)
  std::string unit;    ///< SI unit, "1" for dimensionless
  std::string description;
  double default_value = 0.0;  ///< the value at which the effect is off (the model equals the base)
  double lower = 0.0;
  double upper = 0.0;
  ParameterScale scale = ParameterScale::Linear;
  /// A protocol key ("contact.friction") whose value in the model's protocol is the "off"
  /// value: an effect that re-sets a protocol quantity is off at the protocol's own value
  /// (bind_protocol_defaults in effect_fragment.hpp). `default_value` is then the value for
  /// the DEM module's stock protocol.
  std::string default_from;
  /// Where the quantity is physically meaningful or the LIGGGHTS model accepts it (a contact
  /// angle in [0, 180] degrees, a friction coefficient >= 0): default and bounds must lie
  /// inside, so a user who widens the bounds of a copied effect is told before any run.
  /// JSON "limits": [min, max], null for an open end.
  std::optional<double> limit_min, limit_max;
};

/// Observable signatures an effect is expected to leave; they decide which measurement is
/// recommended when two effects cannot be told apart (docs/calibration.md).
[[nodiscard]] const std::vector<std::string>& signature_names();

struct EffectDescription {
  std::string name;  ///< identifier, equal to the JSON file's stem
  std::string description;
  std::string fragment;                 ///< deck fragment file name, in the same folder
  std::vector<std::string> touches;     ///< protocol keys the fragment changes ("contact.friction")
  std::vector<std::string> signatures;  ///< from signature_names()
  std::vector<EffectParameter> parameters;
  /// Physical settings the fragment uses but calibration does not fit (a capillary bridge's
  /// liquid content and contact angle: measured by the user, not inferred from a triaxial
  /// curve). A model sets them like parameters (effects[].parameters.NAME); otherwise they are
  /// at their default. They never make an effect "on" and are not charged as fitted parameters.
  std::vector<EffectParameter> constants;
  std::string notes;
  std::filesystem::path folder;  ///< where the description was read (empty if built in memory)

  [[nodiscard]] std::filesystem::path fragment_path() const { return folder / fragment; }
  [[nodiscard]] const EffectParameter& parameter(const std::string& name) const;  ///< throws InputError
  /// A parameter or constant by name, or nullptr.
  [[nodiscard]] const EffectParameter* find_setting(const std::string& name) const;
};

/// Every problem found in effect descriptions, one per line: "PATH: key.path: message".
class EffectError : public InputError {
public:
  explicit EffectError(std::vector<std::string> problems);
  [[nodiscard]] const std::vector<std::string>& problems() const { return problems_; }

private:
  std::vector<std::string> problems_;
};

/// Line numbers of the keys and array elements of a JSON text by key path
/// ("parameters[1].default" -> 12), for messages that name the file, line and key.
using JsonLines = std::map<std::string, int>;
/// The text must be valid JSON (parse it first); anything unreadable yields what was found so far.
[[nodiscard]] JsonLines json_key_lines(const std::string& text);

/// Parses and validates one description; `display` prefixes problems (appended, not thrown),
/// with the line of the key when `lines` (of the file's text) is given: "FILE:LINE: key: message".
[[nodiscard]] EffectDescription parse_effect(const nlohmann::json& j, const std::string& display,
                                             std::vector<std::string>& problems, const JsonLines* lines = nullptr);
/// Reads PATH (a .json file); checks that its stem equals "name" and, if check_fragment,
/// that the fragment exists beside it. Throws EffectError listing every problem.
[[nodiscard]] EffectDescription load_effect(const std::filesystem::path& path, bool check_fragment = true);
[[nodiscard]] nlohmann::json to_json(const EffectDescription& effect);

/// The effects found in one or more folders (every *.json in each). A name defined twice is
/// an error naming both files.
class EffectLibrary {
public:
  EffectLibrary() = default;
  explicit EffectLibrary(std::vector<EffectDescription> effects);  ///< throws InputError on duplicates
  [[nodiscard]] static EffectLibrary load(const std::vector<std::filesystem::path>& folders, bool check_fragments = true);

  [[nodiscard]] const EffectDescription& get(const std::string& name) const;  ///< throws InputError listing names
  [[nodiscard]] bool contains(const std::string& name) const;
  [[nodiscard]] std::vector<std::string> names() const;
  [[nodiscard]] const std::vector<EffectDescription>& effects() const { return effects_; }

private:
  std::vector<EffectDescription> effects_;
};

/// One effect switched on with parameter values (user units).
struct EffectSetting {
  std::string effect;
  std::map<std::string, double> parameters;
  friend bool operator==(const EffectSetting&, const EffectSetting&) = default;
};

/// A model: the base triaxial protocol (JSON for the DEM module's options, {} = its
/// defaults) plus effects in the order their fragments are applied.
/// JSON: {"protocol": {...}, "effects": [{"name": "...", "parameters": {"p": 0.1}}, ...],
///        "preparation": {...}}   (optional; preparation.hpp's PreparationSpec)
struct ModelSpec {
  nlohmann::json protocol = nlohmann::json::object();
  std::vector<EffectSetting> effects;
  /// How the packings are prepared: null = as the protocol says (packing.friction); an
  /// object = PreparationSpec (e.g. {"target_packing_fraction": "measured"}).
  nlohmann::json preparation = nullptr;

  /// The model with `setting` added; for an effect already in the model, the setting's
  /// parameters replace the earlier values and the others (e.g. constants the user set) stay.
  [[nodiscard]] ModelSpec with(const EffectSetting& setting) const;
  [[nodiscard]] const EffectSetting* find(const std::string& effect) const;
};

[[nodiscard]] nlohmann::json to_json(const ModelSpec& model);
/// Parses a model; unknown keys and mistyped values throw InputError naming `where.key`.
[[nodiscard]] ModelSpec model_from_json(const nlohmann::json& j, const std::string& where = "model");
/// Checks every effect exists in the library and every parameter (or constant) is known and
/// within its bounds (or at its default); fills parameters and constants not given with their
/// defaults. Throws InputError naming where.effects[i].parameters.NAME.
[[nodiscard]] ModelSpec complete_model(const ModelSpec& model, const EffectLibrary& library,
                                       const std::string& where = "model");

/// The parameters of some effects as one vector, for an optimiser. Order: effects in the
/// order given, parameters in their description's order.
class ParameterSpace {
public:
  struct Entry {
    std::string effect;
    EffectParameter parameter;
  };
  explicit ParameterSpace(const std::vector<EffectDescription>& effects);

  [[nodiscard]] int dimension() const { return static_cast<int>(entries_.size()); }
  [[nodiscard]] const std::vector<Entry>& entries() const { return entries_; }
  /// Every effect, in order, including those without parameters (a switch such as "use
  /// Hertzian contact" is calibrated by evaluating it once).
  [[nodiscard]] const std::vector<std::string>& effects() const { return effects_; }
  [[nodiscard]] std::vector<std::string> names() const;  ///< "effect.parameter"

  /// x in [0, 1] -> value: lower + x (upper - lower), or lower (upper / lower)^x on a log
  /// scale. x outside [0, 1] is clamped (an optimiser may step outside; the value reported
  /// is the one simulated). Throws InputError for a wrong length or non-finite x.
  [[nodiscard]] std::vector<double> from_normalised(const std::vector<double>& x) const;
  /// The inverse; values outside the bounds (an "off" default of 0 on a log scale) clamp to 0 or 1.
  [[nodiscard]] std::vector<double> to_normalised(const std::vector<double>& values) const;
  [[nodiscard]] std::vector<double> defaults() const;
  /// The values (user units) that sit at an end of their range, within `tolerance` of the
  /// range in normalised units, as "effect.parameter = value (its lower bound)": a fit that
  /// ends there may want a value outside the range, or too few seeds to pin it.
  [[nodiscard]] std::vector<std::string> at_range_edge(const std::vector<double>& values, double tolerance = 1e-3) const;
  /// to_normalised(defaults()): where a search starts, the effect (nearly) off.
  [[nodiscard]] std::vector<double> initial_normalised() const { return to_normalised(defaults()); }

  /// Named values, one EffectSetting per effect, parameterless ones included (for ModelSpec::with).
  [[nodiscard]] std::vector<EffectSetting> settings(const std::vector<double>& values) const;
  /// {"effect": {"parameter": value, ...}, ...}
  [[nodiscard]] nlohmann::json values_json(const std::vector<double>& values) const;
  /// Reads values back from settings (missing ones = defaults).
  [[nodiscard]] std::vector<double> values_from(const std::vector<EffectSetting>& settings) const;

private:
  std::vector<std::string> effects_;
  std::vector<Entry> entries_;
};

}  // namespace granevo::calibration
