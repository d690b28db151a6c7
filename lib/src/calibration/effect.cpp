#include "granevo/calibration/effect.hpp"
#include "granevo/calibration/preparation.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <functional>
#include <set>

#include "granevo/calibration/effect_fragment.hpp"
#include "granevo/calibration/effect_styles.hpp"
#include "granevo/io/files.hpp"
#include "text.hpp"

namespace granevo::calibration {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

const std::vector<std::string> kEffectKeys = {"name", "description", "fragment", "touches",
                                              "signatures", "parameters", "constants", "notes"};
const std::vector<std::string> kParameterKeys = {"name",  "unit",  "description", "default",     "lower",
                                                 "upper", "scale", "default_from", "limits"};
const std::vector<std::string> kConstantKeys = {"name", "unit", "description", "default", "lower", "upper", "limits"};

using detail::fmt;
using detail::join;

bool identifier(const std::string& s) {
  if (s.empty() || !(s[0] >= 'a' && s[0] <= 'z')) return false;
  return std::all_of(s.begin(), s.end(), [](char c) { return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_'; });
}

bool parameter_identifier(const std::string& s) {
  if (s.empty() || !(s[0] >= 'a' && s[0] <= 'z')) return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_';
  });
}

bool protocol_key(const std::string& s) {
  if (s.empty() || s.front() == '.' || s.back() == '.' || s.find("..") != std::string::npos) return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '.';
  });
}

struct Checker {
  std::string display;
  std::vector<std::string>& problems;
  const JsonLines* lines = nullptr;
  // The line of `key`, or of the nearest enclosing key that has one (a missing key: its object).
  std::string where(const std::string& key) const {
    if (!lines) return display;
    std::string k = key;
    while (true) {
      if (auto it = lines->find(k); it != lines->end()) return display + ":" + std::to_string(it->second);
      const auto cut = k.find_last_of(".[");
      if (cut == std::string::npos || cut == 0) break;
      k = k.substr(0, cut);
    }
    return display;
  }
  void problem(const std::string& key, const std::string& message, const json* value = nullptr) {
    problems.push_back(where(key) + ": " + key + ": " + message + (value ? ", got " + value->dump() : ""));
  }
  void keys(const json& object, const std::string& where, const std::vector<std::string>& known) {
    for (const auto& [key, value] : object.items())
      if (std::find(known.begin(), known.end(), key) == known.end())
        problem(where + key, "unknown key (known: " + join(known) + ")", &value);
  }
  std::optional<std::string> string(const json& o, const std::string& where, const std::string& key, bool required) {
    if (!o.contains(key)) {
      if (required) problem(where + key, "missing");
      return std::nullopt;
    }
    if (!o.at(key).is_string()) {
      problem(where + key, "must be a string", &o.at(key));
      return std::nullopt;
    }
    return o.at(key).get<std::string>();
  }
  std::optional<double> number(const json& o, const std::string& where, const std::string& key) {
    if (!o.contains(key)) {
      problem(where + key, "missing");
      return std::nullopt;
    }
    const json& v = o.at(key);
    if (!v.is_number() || !std::isfinite(v.get<double>())) {
      problem(where + key, "must be a finite number", &v);
      return std::nullopt;
    }
    return v.get<double>();
  }
  std::vector<std::string> strings(const json& o, const std::string& where, const std::string& key) {
    std::vector<std::string> out;
    if (!o.contains(key)) return out;
    const json& v = o.at(key);
    if (!v.is_array()) {
      problem(where + key, "must be an array of strings", &v);
      return out;
    }
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (!v[i].is_string()) problem(where + key + "[" + std::to_string(i) + "]", "must be a string", &v[i]);
      else out.push_back(v[i].get<std::string>());
    }
    return out;
  }
};

}  // namespace

const std::vector<std::string>& signature_names() {
  static const std::vector<std::string> names = {"small_strain_modulus", "peak_stress",         "large_strain_stress",
                                                 "volumetric_strain",    "pressure_dependence", "unload_reload_modulus",
                                                 "strain_rate_dependence"};
  return names;
}

const EffectParameter* EffectDescription::find_setting(const std::string& p) const {
  for (const auto* list : {&parameters, &constants})
    for (const auto& x : *list)
      if (x.name == p) return &x;
  return nullptr;
}

const EffectParameter& EffectDescription::parameter(const std::string& p) const {
  for (const auto& x : parameters)
    if (x.name == p) return x;
  std::vector<std::string> names;
  for (const auto& x : parameters) names.push_back(x.name);
  throw InputError("effect " + name + " parameter", "must be one of: " + join(names), "'" + p + "'");
}

EffectError::EffectError(std::vector<std::string> problems)
    : InputError([&] {
        std::string msg = "effect descriptions: " + std::to_string(problems.size()) +
                          (problems.size() == 1 ? " problem" : " problems");
        for (const auto& p : problems) msg += "\n" + p;
        return msg;
      }()),
      problems_(std::move(problems)) {}

EffectDescription parse_effect(const json& j, const std::string& display, std::vector<std::string>& problems,
                               const JsonLines* lines) {
  Checker check{display, problems, lines};
  EffectDescription e;
  if (!j.is_object()) {
    check.problem("(top level)", "must be an object with name, description, fragment and parameters");
    return e;
  }
  check.keys(j, "", kEffectKeys);
  if (auto name = check.string(j, "", "name", true)) {
    if (!identifier(*name)) check.problem("name", "must be lower-case letters, digits and '_', starting with a letter", &j.at("name"));
    e.name = *name;
  }
  if (auto d = check.string(j, "", "description", true)) {
    if (d->empty()) check.problem("description", "must not be empty (say what the effect is and what it does)");
    e.description = *d;
  }
  if (auto f = check.string(j, "", "fragment", true)) {
    const fs::path p(*f);
    if (f->empty() || p.has_parent_path() || p.is_absolute())
      check.problem("fragment", "must be a file name in the effect's folder", &j.at("fragment"));
    e.fragment = *f;
  }
  e.touches = check.strings(j, "", "touches");
  for (std::size_t i = 0; i < e.touches.size(); ++i)
    if (!protocol_key(e.touches[i]))
      check.problem("touches[" + std::to_string(i) + "]", "must be a dotted protocol key such as contact.friction",
                    &j.at("touches")[i]);
  e.signatures = check.strings(j, "", "signatures");
  for (std::size_t i = 0; i < e.signatures.size(); ++i) {
    const auto& known = signature_names();
    if (std::find(known.begin(), known.end(), e.signatures[i]) == known.end())
      check.problem("signatures[" + std::to_string(i) + "]", "must be one of: " + join(known), &j.at("signatures")[i]);
  }
  if (auto n = check.string(j, "", "notes", false)) e.notes = *n;

  if (!j.contains("parameters")) check.problem("parameters", "missing (an array, possibly empty)");
  std::set<std::string> seen;
  auto read_list = [&](const std::string& list, bool constants, std::vector<EffectParameter>& out) {
    if (!j.contains(list)) return;
    const json& ps = j.at(list);
    if (!ps.is_array()) {
      check.problem(list, "must be an array", &ps);
      return;
    }
    for (std::size_t i = 0; i < ps.size(); ++i) {
      const std::string where = list + "[" + std::to_string(i) + "].";
      const json& p = ps[i];
      if (!p.is_object()) {
        check.problem(list + "[" + std::to_string(i) + "]", "must be an object", &p);
        continue;
      }
      check.keys(p, where, constants ? kConstantKeys : kParameterKeys);
      EffectParameter x;
      if (auto name = check.string(p, where, "name", true)) {
        if (!parameter_identifier(*name))
          check.problem(where + "name", "must be letters, digits and '_', starting with a lower-case letter", &p.at("name"));
        else if (!seen.insert(*name).second)
          check.problem(where + "name", "duplicate name (parameters and constants share one namespace)", &p.at("name"));
        x.name = *name;
      }
      if (auto unit = check.string(p, where, "unit", true)) {
        if (unit->empty()) check.problem(where + "unit", "must not be empty (\"1\" for dimensionless)");
        x.unit = *unit;
      }
      if (auto d = check.string(p, where, "description", false)) x.description = *d;
      if (auto sc = constants ? std::nullopt : check.string(p, where, "scale", false)) {
        if (*sc == "log") x.scale = ParameterScale::Log;
        else if (*sc != "lin") check.problem(where + "scale", "must be \"lin\" or \"log\"", &p.at("scale"));
      }
      if (auto from = constants ? std::nullopt : check.string(p, where, "default_from", false)) {
        if (!protocol_key(*from))
          check.problem(where + "default_from", "must be a dotted protocol key such as contact.friction", &p.at("default_from"));
        x.default_from = *from;
      }
      if (p.contains("limits")) {
        const json& l = p.at("limits");
        auto end_ok = [](const json& v) { return v.is_null() || (v.is_number() && std::isfinite(v.get<double>())); };
        if (!l.is_array() || l.size() != 2 || !end_ok(l[0]) || !end_ok(l[1])) {
          check.problem(where + "limits", "must be [min, max] (numbers, null for an open end)", &l);
        } else {
          if (l[0].is_number()) x.limit_min = l[0].get<double>();
          if (l[1].is_number()) x.limit_max = l[1].get<double>();
          if (x.limit_min && x.limit_max && !(*x.limit_max > *x.limit_min))
            check.problem(where + "limits", "max must be > min", &l);
        }
      }
      const auto def = check.number(p, where, "default");
      const auto lo = check.number(p, where, "lower");
      const auto hi = check.number(p, where, "upper");
      if (def) x.default_value = *def;
      if (lo) x.lower = *lo;
      if (hi) x.upper = *hi;
      if (lo && hi && !(*hi > *lo)) check.problem(where + "upper", "must be > lower (" + to_message(*lo) + ")", &p.at("upper"));
      if (lo && x.scale == ParameterScale::Log && !(*lo > 0.0))
        check.problem(where + "lower", "must be > 0 on a log scale", &p.at("lower"));
      if (def && lo && hi && *hi > *lo) {
        const bool inside = *def >= *lo && *def <= *hi;
        const bool log_off = !constants && x.scale == ParameterScale::Log && *def == 0.0;
        if (!inside && !log_off)
          check.problem(where + "default",
                        "must lie in [lower, upper] = [" + to_message(*lo) + ", " + to_message(*hi) + "]" +
                            (constants ? "" : " (or be 0, meaning off, on a log scale)"),
                        &p.at("default"));
      }
      // Physical limits: the default (the off value) and the search bounds must be admissible.
      const std::string limits = "[" + (x.limit_min ? to_message(*x.limit_min) : std::string("-inf")) + ", " +
                                 (x.limit_max ? to_message(*x.limit_max) : std::string("inf")) + "]" +
                                 (x.unit.empty() || x.unit == "1" ? "" : " " + x.unit);
      auto outside = [&](double v) { return (x.limit_min && v < *x.limit_min) || (x.limit_max && v > *x.limit_max); };
      for (const char* key : {"lower", "upper", "default"}) {
        const std::optional<double>& v = std::string(key) == "lower" ? lo : std::string(key) == "upper" ? hi : def;
        if (v && outside(*v))
          check.problem(where + key, "lies outside the limits " + limits + " where the quantity is meaningful", &p.at(key));
      }
      out.push_back(x);
    }
  };
  read_list("parameters", false, e.parameters);
  read_list("constants", true, e.constants);
  return e;
}

JsonLines json_key_lines(const std::string& text) {
  JsonLines out;
  std::size_t i = 0;
  int line = 1;
  auto skip = [&] {
    while (i < text.size() && std::isspace(static_cast<unsigned char>(text[i]))) {
      if (text[i] == '\n') ++line;
      ++i;
    }
  };
  auto string_token = [&]() -> std::string {  // at '"'
    std::string s;
    ++i;
    while (i < text.size() && text[i] != '"') {
      if (text[i] == '\\' && i + 1 < text.size()) {
        s += text[i + 1];
        i += 2;
        continue;
      }
      if (text[i] == '\n') ++line;
      s += text[i++];
    }
    ++i;
    return s;
  };
  std::function<void(const std::string&)> value = [&](const std::string& path) {
    skip();
    if (i >= text.size()) return;
    if (!path.empty()) out.emplace(path, line);
    const char c = text[i];
    if (c == '{') {
      ++i;
      while (true) {
        skip();
        if (i >= text.size() || text[i] == '}') break;
        if (text[i] != '"') return;  // not JSON: stop
        const int key_line = line;
        const std::string key = string_token();
        const std::string sub = path.empty() ? key : path + "." + key;
        out.emplace(sub, key_line);
        skip();
        if (i < text.size() && text[i] == ':') ++i;
        value(sub);
        skip();
        if (i < text.size() && text[i] == ',') ++i;
      }
      ++i;
    } else if (c == '[') {
      ++i;
      for (int k = 0;; ++k) {
        skip();
        if (i >= text.size() || text[i] == ']') break;
        value(path + "[" + std::to_string(k) + "]");
        skip();
        if (i < text.size() && text[i] == ',') ++i;
      }
      ++i;
    } else if (c == '"') {
      (void)string_token();
    } else {
      while (i < text.size() && !std::isspace(static_cast<unsigned char>(text[i])) && text[i] != ',' && text[i] != '}' &&
             text[i] != ']')
        ++i;
    }
  };
  value("");
  return out;
}

EffectDescription load_effect(const fs::path& path, bool check_fragment) {
  std::vector<std::string> problems;
  json j;
  JsonLines lines;
  try {
    j = io::read_json(path);
    lines = json_key_lines(io::read_text(path));
  } catch (const std::exception& ex) {
    throw EffectError({ex.what()});
  }
  EffectDescription e = parse_effect(j, path.string(), problems, &lines);
  e.folder = path.parent_path();
  if (!e.name.empty() && e.name != path.stem().string())
    problems.push_back(path.string() + ": name: must equal the file name '" + path.stem().string() + "', got \"" +
                       e.name + "\"");
  const fs::path fragment(e.fragment);
  if (check_fragment && !e.fragment.empty() && !fragment.has_parent_path() && !fragment.is_absolute()) {
    if (!fs::is_regular_file(e.fragment_path())) {
      problems.push_back(path.string() + ": fragment: " + e.fragment_path().string() + " does not exist");
    } else {
      // The fragment's own syntax, and its agreement with the description (touches, parameters).
      const EffectFragment f = parse_fragment(io::read_text(e.fragment_path()), e.fragment_path().string(), problems);
      calibration::check_fragment(e, f, problems);
      // The LIGGGHTS contact models it names, against the installed build.
      check_fragment_styles(f, installed_liggghts_styles(), problems);
    }
  }
  if (!problems.empty()) throw EffectError(std::move(problems));
  return e;
}

json to_json(const EffectDescription& e) {
  auto list = [](const std::vector<EffectParameter>& ps, bool constants) {
    json out = json::array();
    for (const auto& p : ps) {
      json pj = {{"name", p.name}, {"unit", p.unit}, {"default", p.default_value}, {"lower", p.lower}, {"upper", p.upper}};
      if (!constants) pj["scale"] = p.scale == ParameterScale::Log ? "log" : "lin";
      if (!p.description.empty()) pj["description"] = p.description;
      if (!p.default_from.empty()) pj["default_from"] = p.default_from;
      if (p.limit_min || p.limit_max)
        pj["limits"] = {p.limit_min ? json(*p.limit_min) : json(nullptr), p.limit_max ? json(*p.limit_max) : json(nullptr)};
      out.push_back(pj);
    }
    return out;
  };
  json j = {{"name", e.name},
            {"description", e.description},
            {"fragment", e.fragment},
            {"touches", e.touches},
            {"signatures", e.signatures},
            {"parameters", list(e.parameters, false)}};
  if (!e.constants.empty()) j["constants"] = list(e.constants, true);
  if (!e.notes.empty()) j["notes"] = e.notes;
  return j;
}

EffectLibrary::EffectLibrary(std::vector<EffectDescription> effects) : effects_(std::move(effects)) {
  for (std::size_t i = 0; i < effects_.size(); ++i)
    for (std::size_t k = 0; k < i; ++k)
      if (effects_[i].name == effects_[k].name)
        throw InputError("effect " + effects_[i].name, "is defined twice",
                         (effects_[k].folder / (effects_[k].name + ".json")).string() + " and " +
                             (effects_[i].folder / (effects_[i].name + ".json")).string());
}

EffectLibrary EffectLibrary::load(const std::vector<fs::path>& folders, bool check_fragments) {
  std::vector<std::string> problems;
  std::vector<EffectDescription> effects;
  std::map<std::string, fs::path> where;
  for (const auto& folder : folders) {
    if (!fs::is_directory(folder)) {
      problems.push_back(folder.string() + ": not a folder of effect descriptions");
      continue;
    }
    std::vector<fs::path> files;
    for (const auto& entry : fs::directory_iterator(folder))
      if (entry.is_regular_file() && entry.path().extension() == ".json") files.push_back(entry.path());
    std::sort(files.begin(), files.end());
    for (const auto& file : files) {
      try {
        EffectDescription e = load_effect(file, check_fragments);
        if (auto [it, inserted] = where.emplace(e.name, file); !inserted) {
          problems.push_back(file.string() + ": name: \"" + e.name + "\" is already defined in " + it->second.string());
          continue;
        }
        effects.push_back(std::move(e));
      } catch (const EffectError& ex) {
        problems.insert(problems.end(), ex.problems().begin(), ex.problems().end());
      }
    }
  }
  if (!problems.empty()) throw EffectError(std::move(problems));
  return EffectLibrary(std::move(effects));
}

const EffectDescription& EffectLibrary::get(const std::string& name) const {
  for (const auto& e : effects_)
    if (e.name == name) return e;
  throw InputError("effect", "must be one of: " + join(names()), "'" + name + "'");
}

bool EffectLibrary::contains(const std::string& name) const {
  return std::any_of(effects_.begin(), effects_.end(), [&](const auto& e) { return e.name == name; });
}

std::vector<std::string> EffectLibrary::names() const {
  std::vector<std::string> out;
  for (const auto& e : effects_) out.push_back(e.name);
  return out;
}

ModelSpec ModelSpec::with(const EffectSetting& setting) const {
  ModelSpec out = *this;
  auto it = std::find_if(out.effects.begin(), out.effects.end(), [&](const auto& s) { return s.effect == setting.effect; });
  if (it != out.effects.end()) {
    for (const auto& [name, value] : setting.parameters) it->parameters[name] = value;
  } else {
    out.effects.push_back(setting);
  }
  return out;
}

const EffectSetting* ModelSpec::find(const std::string& effect) const {
  for (const auto& s : effects)
    if (s.effect == effect) return &s;
  return nullptr;
}

json to_json(const ModelSpec& model) {
  json effects = json::array();
  for (const auto& s : model.effects) effects.push_back({{"name", s.effect}, {"parameters", s.parameters}});
  json j = {{"protocol", model.protocol}, {"effects", effects}};
  if (!model.preparation.is_null()) j["preparation"] = model.preparation;
  return j;
}

ModelSpec model_from_json(const json& j, const std::string& where) {
  if (!j.is_object()) throw InputError(where, "must be an object with protocol and effects", j.dump());
  for (const auto& [key, value] : j.items())
    if (key != "protocol" && key != "effects" && key != "preparation")
      throw InputError(where + "." + key, "is not a known key (protocol, effects, preparation)", value.dump());
  ModelSpec m;
  if (j.contains("preparation") && !j["preparation"].is_null()) {
    (void)preparation_spec(j["preparation"], where + ".preparation");  // every problem named now
    m.preparation = j["preparation"];
  }
  if (j.contains("protocol")) {
    if (!j["protocol"].is_object()) throw InputError(where + ".protocol", "must be an object", j["protocol"].dump());
    m.protocol = j["protocol"];
  }
  if (j.contains("effects")) {
    const json& es = j["effects"];
    if (!es.is_array()) throw InputError(where + ".effects", "must be an array", es.dump());
    for (std::size_t i = 0; i < es.size(); ++i) {
      const std::string at = where + ".effects[" + std::to_string(i) + "]";
      const json& e = es[i];
      if (!e.is_object()) throw InputError(at, "must be an object with name and parameters", e.dump());
      for (const auto& [key, value] : e.items())
        if (key != "name" && key != "parameters")
          throw InputError(at + "." + key, "is not a known key (name, parameters)", value.dump());
      if (!e.contains("name") || !e["name"].is_string())
        throw InputError(at + ".name", "must be a string", e.value("name", json()).dump());
      EffectSetting s{e["name"].get<std::string>(), {}};
      if (m.find(s.effect)) throw InputError(at + ".name", "names an effect given twice", "\"" + s.effect + "\"");
      if (e.contains("parameters")) {
        if (!e["parameters"].is_object())
          throw InputError(at + ".parameters", "must be an object {name: value}", e["parameters"].dump());
        for (const auto& [key, value] : e["parameters"].items()) {
          if (!value.is_number() || !std::isfinite(value.get<double>()))
            throw InputError(at + ".parameters." + key, "must be a finite number", value.dump());
          s.parameters[key] = value.get<double>();
        }
      }
      m.effects.push_back(std::move(s));
    }
  }
  return m;
}

ModelSpec complete_model(const ModelSpec& model, const EffectLibrary& library, const std::string& where) {
  ModelSpec out = model;
  for (std::size_t i = 0; i < out.effects.size(); ++i) {
    auto& s = out.effects[i];
    const std::string at = where + ".effects[" + std::to_string(i) + "]";
    if (!library.contains(s.effect))
      throw InputError(at + ".name", "must be one of: " + join(library.names()), "\"" + s.effect + "\"");
    const auto& d = library.get(s.effect);
    for (const auto& [key, value] : s.parameters) {
      const EffectParameter* it = d.find_setting(key);
      if (!it) {
        std::vector<std::string> names;
        for (const auto& p : d.parameters) names.push_back(p.name);
        for (const auto& p : d.constants) names.push_back(p.name + " (constant)");
        throw InputError(at + ".parameters." + key, "is not a parameter of " + s.effect + " (" + join(names) + ")",
                         to_message(value));
      }
      if (!(value >= it->lower && value <= it->upper) && value != it->default_value)
        throw InputError(at + ".parameters." + key,
                         "must lie in [" + to_message(it->lower) + ", " + to_message(it->upper) + "] " + it->unit,
                         to_message(value));
    }
    for (const auto* list : {&d.parameters, &d.constants})
      for (const auto& p : *list)
        if (!s.parameters.count(p.name)) s.parameters[p.name] = p.default_value;
  }
  return out;
}

ParameterSpace::ParameterSpace(const std::vector<EffectDescription>& effects) {
  std::set<std::string> seen;
  for (const auto& e : effects) {
    if (!seen.insert(e.name).second) throw InputError("parameter space", "lists an effect twice", "'" + e.name + "'");
    effects_.push_back(e.name);
    for (const auto& p : e.parameters) entries_.push_back({e.name, p});
  }
}

std::vector<std::string> ParameterSpace::names() const {
  std::vector<std::string> out;
  for (const auto& e : entries_) out.push_back(e.effect + "." + e.parameter.name);
  return out;
}

std::vector<double> ParameterSpace::from_normalised(const std::vector<double>& x) const {
  if (x.size() != entries_.size())
    throw InputError("parameter vector", "must have " + std::to_string(entries_.size()) + " entries",
                     std::to_string(x.size()));
  std::vector<double> v(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(x[i])) throw InputError("parameter vector[" + std::to_string(i) + "]", "must be finite", to_message(x[i]));
    const double t = std::clamp(x[i], 0.0, 1.0);
    const auto& p = entries_[i].parameter;
    v[i] = p.scale == ParameterScale::Log ? p.lower * std::pow(p.upper / p.lower, t) : p.lower + t * (p.upper - p.lower);
    v[i] = std::clamp(v[i], p.lower, p.upper);
  }
  return v;
}

std::vector<double> ParameterSpace::to_normalised(const std::vector<double>& values) const {
  if (values.size() != entries_.size())
    throw InputError("parameter values", "must have " + std::to_string(entries_.size()) + " entries",
                     std::to_string(values.size()));
  std::vector<double> x(values.size());
  for (std::size_t i = 0; i < values.size(); ++i) {
    const auto& p = entries_[i].parameter;
    const double v = std::clamp(values[i], p.lower, p.upper);
    x[i] = p.scale == ParameterScale::Log ? std::log(v / p.lower) / std::log(p.upper / p.lower)
                                          : (v - p.lower) / (p.upper - p.lower);
    x[i] = std::clamp(x[i], 0.0, 1.0);
  }
  return x;
}

std::vector<std::string> ParameterSpace::at_range_edge(const std::vector<double>& values, double tolerance) const {
  const std::vector<double> x = to_normalised(values);
  std::vector<std::string> out;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const bool low = x[i] <= tolerance, high = x[i] >= 1.0 - tolerance;
    if (!low && !high) continue;
    const auto& e = entries_[i];
    out.push_back(e.effect + "." + e.parameter.name + " = " + fmt("%.4g", values[i]) +
                  (low ? " (its lower bound)" : " (its upper bound)"));
  }
  return out;
}

std::vector<double> ParameterSpace::defaults() const {
  std::vector<double> v;
  for (const auto& e : entries_) v.push_back(e.parameter.default_value);
  return v;
}

std::vector<EffectSetting> ParameterSpace::settings(const std::vector<double>& values) const {
  if (values.size() != entries_.size())
    throw InputError("parameter values", "must have " + std::to_string(entries_.size()) + " entries",
                     std::to_string(values.size()));
  std::vector<EffectSetting> out;
  for (const auto& name : effects_) out.push_back({name, {}});
  for (std::size_t i = 0; i < entries_.size(); ++i)
    for (auto& s : out)
      if (s.effect == entries_[i].effect) s.parameters[entries_[i].parameter.name] = values[i];
  return out;
}

json ParameterSpace::values_json(const std::vector<double>& values) const {
  json j = json::object();
  for (const auto& s : settings(values)) j[s.effect] = s.parameters;
  return j;
}

std::vector<double> ParameterSpace::values_from(const std::vector<EffectSetting>& settings) const {
  std::vector<double> v = defaults();
  for (std::size_t i = 0; i < entries_.size(); ++i)
    for (const auto& s : settings)
      if (s.effect == entries_[i].effect)
        if (auto it = s.parameters.find(entries_[i].parameter.name); it != s.parameters.end()) v[i] = it->second;
  return v;
}

}  // namespace granevo::calibration
