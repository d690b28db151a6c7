#pragma once
/// An effect's deck fragment: protocol changes ("#@set KEY = VALUE") and LIGGGHTS deck text
/// for the template's hooks ("#@hook NAME"), with `{{expression}}` placeholders over the
/// effect's parameters, the protocol's numbers (by dotted key) and derived quantities. Applying
/// a fragment to a protocol (as JSON) is pure computation: the DEM module validates the result.
///   EffectFragment f = load_fragment(library.get("rolling_resistance"));
///   json p = apply_fragment(f, full_protocol_json, variables, "rolling_resistance");
/// The format is documented in docs/calibration.md ("Writing an effect").
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "granevo/calibration/effect.hpp"
#include "granevo/calibration/expression.hpp"

namespace granevo::calibration {

/// "#@set KEY = VALUE": after substitution VALUE is JSON (a number, string, object, ...).
/// "#@let NAME = EXPRESSION": a named number for the placeholders after it.
struct FragmentSetting {
  bool let = false;
  std::string key;    ///< protocol key (set) or name (let)
  std::string value;  ///< JSON text with placeholders (set) or an expression (let)
  int line = 0;
};

/// Deck text for one hook (setup, after_packing, before_shear, finish), in file order.
struct FragmentHook {
  std::string hook;
  std::string text;
  int first_line = 0;
};

struct EffectFragment {
  std::string display;  ///< the file, for messages
  std::vector<FragmentSetting> settings;
  std::vector<FragmentHook> hooks;
};

/// The hooks a fragment may fill (the deck template's hook_* placeholders).
[[nodiscard]] const std::vector<std::string>& fragment_hooks();

/// Parses fragment text; appends problems "DISPLAY:LINE: message" (syntax of directives and
/// placeholders, unknown hooks, deck text before the first #@hook). Directives (#@set, #@let)
/// are applied in file order wherever they stand; hook text runs to the next #@hook.
[[nodiscard]] EffectFragment parse_fragment(const std::string& text, const std::string& display,
                                            std::vector<std::string>& problems);

/// Checks a description against its fragment: every #@set key is listed in `touches`, and
/// every name without a '.' is one of the effect's parameters or a #@let defined above it.
/// Appends problems.
void check_fragment(const EffectDescription& effect, const EffectFragment& fragment, std::vector<std::string>& problems);

/// Reads and parses effect.fragment_path(); throws EffectError listing every problem.
[[nodiscard]] EffectFragment load_fragment(const EffectDescription& effect);

/// Replaces every {{expression}} in `text` by its value (the shortest exact decimal); throws
/// InputError naming `where` for an unknown name or a syntax error.
[[nodiscard]] std::string substitute_placeholders(const std::string& text, const Variables& variables,
                                                  const std::string& where);

/// Every finite number of a JSON object by dotted key ("contact.friction"); arrays and
/// non-numbers are left out. `prefix` is prepended to every key.
[[nodiscard]] Variables numeric_leaves(const nlohmann::json& object, const std::string& prefix = "");

/// Sets the value at a dotted key, creating objects on the way; throws InputError when the
/// path runs through a non-object.
void set_dotted(nlohmann::json& object, const std::string& key, nlohmann::json value, const std::string& where);
/// The value at a dotted key, or nullptr.
[[nodiscard]] const nlohmann::json* find_dotted(const nlohmann::json& object, const std::string& key);

/// The protocol (complete JSON) with the fragment applied: every #@let and #@set in order
/// (names: `variables` (parameters, derived.*), the #@let values so far and the protocol's
/// numbers as set so far), then the hook texts appended to protocol.deck.fragments. `where`
/// names the effect in errors.
[[nodiscard]] nlohmann::json apply_fragment(const EffectFragment& fragment, const nlohmann::json& protocol,
                                            const Variables& variables, const std::string& where);

/// True when every parameter of `setting` equals its default (the effect is off and is not
/// applied, so the model equals the base model exactly). A switch (no parameters) is never off.
[[nodiscard]] bool effect_is_off(const EffectDescription& effect, const EffectSetting& setting);

/// For parameters with `default_from` (a protocol key), the default becomes that key's value
/// in `protocol` (complete JSON); throws InputError when it is missing, not a number or
/// outside the parameter's bounds.
[[nodiscard]] EffectDescription bind_protocol_defaults(const EffectDescription& effect, const nlohmann::json& protocol);
[[nodiscard]] EffectLibrary bind_protocol_defaults(const EffectLibrary& library, const nlohmann::json& protocol);

}  // namespace granevo::calibration
