#pragma once
/// Arithmetic on named numbers, for effect fragments: `{{1 - spread}}`,
/// `{{derived.normal_stiffness_N_per_m / sqrt(0.5 * particles.sphere_radius_m * delta)}}`.
/// Numbers, names (letters, digits, '_' and '.', starting with a letter), + - * / ^ (power,
/// right-associative), unary minus, parentheses and the functions sqrt, cbrt, exp, log, abs,
/// cos, sin, tan (radians), round, floor, ceil, pow(a, b), min(a, b, ...), max(a, b, ...), and
/// value_or(NAME, FALLBACK): NAME's value where it is defined, else FALLBACK (a protocol key
/// an earlier effect may have set, e.g. value_or(contact.properties.UnloadingStiffness, 1)).
///   double v = evaluate_expression("2 * pi * x", {{"x", 0.5}}, "friction.liggghts:12");
#include <map>
#include <string>
#include <vector>

namespace granevo::calibration {

using Variables = std::map<std::string, double>;

/// Evaluates `text`; throws InputError naming `where`, the expression and the problem (syntax,
/// unknown name, unknown function, non-finite result). `pi` is always defined.
[[nodiscard]] double evaluate_expression(const std::string& text, const Variables& variables, const std::string& where);

/// The names an expression refers to (functions excluded), in order of appearance; throws
/// InputError for a syntax error.
[[nodiscard]] std::vector<std::string> expression_names(const std::string& text, const std::string& where);

}  // namespace granevo::calibration
