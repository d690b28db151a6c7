#include "granevo/calibration/effect_fragment.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <set>
#include <sstream>

#include "granevo/error.hpp"
#include "granevo/io/files.hpp"

namespace granevo::calibration {

using nlohmann::json;

namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

bool dotted_key(const std::string& s) {
  if (s.empty() || s.front() == '.' || s.back() == '.' || s.find("..") != std::string::npos) return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '.';
  });
}

// The {{...}} placeholders of a text: (start, end past "}}", expression).
struct Placeholder {
  std::size_t begin = 0, end = 0;
  std::string expression;
};

std::vector<Placeholder> placeholders(const std::string& text, std::string* error) {
  std::vector<Placeholder> out;
  std::size_t pos = 0;
  while ((pos = text.find("{{", pos)) != std::string::npos) {
    const std::size_t close = text.find("}}", pos + 2);
    if (close == std::string::npos) {
      if (error) *error = "'{{' without a closing '}}'";
      return out;
    }
    out.push_back({pos, close + 2, trim(text.substr(pos + 2, close - pos - 2))});
    pos = close + 2;
  }
  return out;
}

// The shortest text that reads back as the same double.
std::string number_text(double v) {
  char buf[64];
  for (int digits = 15; digits <= 17; ++digits) {
    std::snprintf(buf, sizeof buf, "%.*g", digits, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  return buf;
}

}  // namespace

// The deck's hooks (dem::deck_hooks()); repeated here because this file builds without the
// DEM module. A test with the DEM module asserts the two lists are equal.
const std::vector<std::string>& fragment_hooks() {
  static const std::vector<std::string> hooks = {"setup", "after_packing", "before_shear", "finish"};
  return hooks;
}

EffectFragment parse_fragment(const std::string& text, const std::string& display, std::vector<std::string>& problems) {
  EffectFragment f;
  f.display = display;
  std::istringstream in(text);
  std::string line;
  int number = 0;
  FragmentHook* hook = nullptr;
  bool skipping = false;  // the text of an unknown hook (reported once, at its #@hook line)
  auto problem = [&](const std::string& message) { problems.push_back(display + ":" + std::to_string(number) + ": " + message); };
  auto check_placeholders = [&](const std::string& s) {
    std::string error;
    for (const auto& p : placeholders(s, &error)) {
      if (p.expression.empty()) {
        problem("empty placeholder '{{}}'");
        continue;
      }
      try {
        (void)expression_names(p.expression, "placeholder");
      } catch (const InputError& e) {
        problem(e.what());
      }
    }
    if (!error.empty()) problem(error);
  };
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::string t = trim(line);
    if (t.rfind("#@set", 0) == 0 || t.rfind("#@let", 0) == 0) {
      const bool let = t.rfind("#@let", 0) == 0;
      const std::string directive = let ? "#@let" : "#@set";
      if (t.size() > 5 && t[5] != ' ' && t[5] != '\t') {
        problem("unknown directive '" + t.substr(0, t.find_first_of(" \t")) + "' (known: #@set, #@let, #@hook)");
        continue;
      }
      const std::string rest = trim(t.substr(5));
      const auto eq = rest.find('=');
      if (eq == std::string::npos) {
        problem(directive + " needs '" + (let ? "NAME = EXPRESSION" : "KEY = VALUE") + "', got '" + rest + "'");
        continue;
      }
      FragmentSetting s{let, trim(rest.substr(0, eq)), trim(rest.substr(eq + 1)), number};
      if (let && (s.key.empty() || s.key.find('.') != std::string::npos || !dotted_key(s.key) ||
                  !std::isalpha(static_cast<unsigned char>(s.key[0]))))
        problem("#@let: '" + s.key + "' is not a name (letters, digits, '_', no '.')");
      if (!let && !dotted_key(s.key)) problem("#@set: '" + s.key + "' is not a dotted protocol key such as contact.friction");
      if (s.value.empty()) problem(directive + " " + s.key + ": the value is missing");
      if (let) {
        try {
          (void)expression_names(s.value, "#@let " + s.key);
        } catch (const InputError& e) {
          problem(e.what());
        }
      } else {
        check_placeholders(s.value);
      }
      f.settings.push_back(std::move(s));
      continue;
    }
    if (t.rfind("#@hook", 0) == 0) {
      const std::string name = trim(t.substr(6));
      const auto& hooks = fragment_hooks();
      if (std::find(hooks.begin(), hooks.end(), name) == hooks.end()) {
        problem("#@hook: unknown hook '" + name + "' (hooks: setup, after_packing, before_shear, finish)");
        hook = nullptr;
        skipping = true;
        continue;
      }
      f.hooks.push_back({name, "", number + 1});
      hook = &f.hooks.back();
      skipping = false;
      continue;
    }
    if (t.rfind("#@", 0) == 0) {
      problem("unknown directive '" + t.substr(0, t.find_first_of(" \t")) + "' (known: #@set, #@let, #@hook)");
      continue;
    }
    if (!hook) {
      if (!skipping && !t.empty() && t[0] != '#') problem("deck text before the first '#@hook NAME' line: '" + t + "'");
      continue;
    }
    check_placeholders(line);
    hook->text += line + "\n";
  }
  return f;
}

void check_fragment(const EffectDescription& effect, const EffectFragment& fragment, std::vector<std::string>& problems) {
  std::set<std::string> known;
  for (const auto& p : effect.parameters) known.insert(p.name);
  for (const auto& p : effect.constants) known.insert(p.name);
  auto check_expression = [&](const std::string& expression, int line) {
    std::vector<std::string> names;
    try {
      names = expression_names(expression, "placeholder");
    } catch (const InputError&) {
      return;  // reported by parse_fragment
    }
    for (const auto& n : names)
      if (n.find('.') == std::string::npos && !known.count(n))
        problems.push_back(fragment.display + ":" + std::to_string(line) + ": '" + expression + "': '" + n +
                           "' is not a parameter of " + effect.name +
                           ", nor one of its constants or a #@let above (names with a '.' are protocol keys or derived.*)");
  };
  auto check_text = [&](const std::string& text, int line) {
    for (const auto& p : placeholders(text, nullptr)) check_expression(p.expression, line);
  };
  for (const auto& s : fragment.settings) {
    if (s.let) {
      check_expression(s.value, s.line);
      known.insert(s.key);
      continue;
    }
    if (std::find(effect.touches.begin(), effect.touches.end(), s.key) == effect.touches.end())
      problems.push_back(fragment.display + ":" + std::to_string(s.line) + ": #@set " + s.key +
                         ": the key must be listed in the description's \"touches\"");
    check_text(s.value, s.line);
  }
  for (const auto& h : fragment.hooks) {
    std::istringstream in(h.text);
    std::string line;
    int n = h.first_line;
    while (std::getline(in, line)) check_text(line, n++);
  }
}

EffectFragment load_fragment(const EffectDescription& effect) {
  std::vector<std::string> problems;
  std::string text;
  try {
    text = io::read_text(effect.fragment_path());
  } catch (const std::exception& e) {
    throw EffectError({effect.name + ": fragment: " + e.what()});
  }
  EffectFragment f = parse_fragment(text, effect.fragment_path().string(), problems);
  check_fragment(effect, f, problems);
  if (!problems.empty()) throw EffectError(std::move(problems));
  return f;
}

std::string substitute_placeholders(const std::string& text, const Variables& variables, const std::string& where) {
  std::string error;
  const auto list = placeholders(text, &error);
  if (!error.empty()) throw InputError(where + ": " + error);
  std::string out;
  std::size_t pos = 0;
  for (const auto& p : list) {
    out += text.substr(pos, p.begin - pos);
    out += number_text(evaluate_expression(p.expression, variables, where));
    pos = p.end;
  }
  return out + text.substr(pos);
}

Variables numeric_leaves(const json& object, const std::string& prefix) {
  Variables out;
  if (!object.is_object()) return out;
  for (const auto& [key, value] : object.items()) {
    const std::string name = prefix + key;
    if (value.is_number()) {
      const double v = value.get<double>();
      if (std::isfinite(v)) out[name] = v;
    } else if (value.is_object()) {
      for (auto& [k, v] : numeric_leaves(value, name + ".")) out[k] = v;
    }
  }
  return out;
}

const json* find_dotted(const json& object, const std::string& key) {
  const json* node = &object;
  std::size_t start = 0;
  while (true) {
    const std::size_t dot = key.find('.', start);
    const std::string part = key.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    if (!node->is_object()) return nullptr;
    const auto it = node->find(part);
    if (it == node->end()) return nullptr;
    node = &*it;
    if (dot == std::string::npos) return node;
    start = dot + 1;
  }
}

void set_dotted(json& object, const std::string& key, json value, const std::string& where) {
  json* node = &object;
  std::size_t start = 0;
  while (true) {
    const std::size_t dot = key.find('.', start);
    const std::string part = key.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    if (node->is_null()) *node = json::object();
    if (!node->is_object())
      throw InputError(where + ": #@set " + key + ": '" + key.substr(0, start ? start - 1 : 0) +
                       "' is not an object in the protocol");
    if (dot == std::string::npos) {
      (*node)[part] = std::move(value);
      return;
    }
    node = &(*node)[part];
    start = dot + 1;
  }
}

json apply_fragment(const EffectFragment& fragment, const json& protocol, const Variables& variables,
                    const std::string& where) {
  json out = protocol;
  Variables lets;
  auto names_now = [&] {
    Variables vars = numeric_leaves(out);
    for (const auto& [k, v] : variables) vars[k] = v;
    for (const auto& [k, v] : lets) vars[k] = v;
    return vars;
  };
  for (const auto& s : fragment.settings) {
    const std::string at = where + " (" + fragment.display + ":" + std::to_string(s.line) + ")";
    if (s.let) {
      lets[s.key] = evaluate_expression(s.value, names_now(), at + ": #@let " + s.key);
      continue;
    }
    const std::string text = substitute_placeholders(s.value, names_now(), at);
    json value;
    try {
      value = json::parse(text);
    } catch (const json::parse_error&) {
      throw InputError(at + ": #@set " + s.key + ": the value is not JSON after substitution: '" + text + "'");
    }
    set_dotted(out, s.key, std::move(value), at);
  }
  if (!fragment.hooks.empty()) {
    const Variables vars = names_now();
    json& deck = out["deck"];
    if (!deck.is_object()) deck = json::object();
    json& list = deck["fragments"];
    if (!list.is_array()) list = json::array();
    for (const auto& h : fragment.hooks) {
      const std::string at = where + " (" + fragment.display + ":" + std::to_string(h.first_line) + ")";
      list.push_back({{"hook", h.hook}, {"text", "# " + where + "\n" + substitute_placeholders(h.text, vars, at)}});
    }
  }
  return out;
}

bool effect_is_off(const EffectDescription& effect, const EffectSetting& setting) {
  if (effect.parameters.empty()) return false;
  for (const auto& p : effect.parameters) {
    const auto it = setting.parameters.find(p.name);
    if (it == setting.parameters.end()) continue;
    // Tolerance: a search started at the off value maps it to [0, 1] and back.
    const double tolerance = 1e-9 * std::max(std::abs(p.upper - p.lower), std::abs(p.default_value));
    if (std::abs(it->second - p.default_value) > tolerance) return false;
  }
  return true;
}

EffectDescription bind_protocol_defaults(const EffectDescription& effect, const json& protocol) {
  EffectDescription out = effect;
  for (auto& p : out.parameters) {
    if (p.default_from.empty()) continue;
    const std::string where = "effect " + effect.name + " parameter " + p.name + " (default_from " + p.default_from + ")";
    const json* v = find_dotted(protocol, p.default_from);
    if (!v || !v->is_number())
      throw InputError(where, "must name a number in the protocol", v ? v->dump() : "nothing");
    const double value = v->get<double>();
    if (!(value >= p.lower && value <= p.upper))
      throw InputError(where,
                       "the model's value must lie in the effect's bounds [" + to_message(p.lower) + ", " +
                           to_message(p.upper) + "] " + p.unit + " (widen them in " + effect.name + ".json)",
                       to_message(value));
    p.default_value = value;
  }
  return out;
}

EffectLibrary bind_protocol_defaults(const EffectLibrary& library, const json& protocol) {
  std::vector<EffectDescription> effects;
  for (const auto& e : library.effects()) effects.push_back(bind_protocol_defaults(e, protocol));
  return EffectLibrary(std::move(effects));
}

}  // namespace granevo::calibration
