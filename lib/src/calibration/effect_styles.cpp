#include "granevo/calibration/effect_styles.hpp"

#include <array>
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <sstream>

namespace granevo::calibration {

namespace {

std::vector<std::string> words(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> out;
  for (std::string w; in >> w;) out.push_back(w);
  return out;
}

// "* Normal models for pair gran:" -> "normal"; "* Fix styles" -> "fix".
std::string category_of(const std::string& header) {
  const auto w = words(header.substr(1));
  if (w.empty()) return "";
  std::string c = w[0];
  for (auto& ch : c) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return c;
}

const std::map<std::string, std::string>& model_keys() {
  static const std::map<std::string, std::string> keys = {{"contact.normal_model", "normal"},
                                                          {"contact.tangential_model", "tangential"},
                                                          {"contact.cohesion_model", "cohesion"},
                                                          {"contact.rolling_model", "rolling"}};
  return keys;
}

const std::map<std::string, std::string>& model_keywords() {
  static const std::map<std::string, std::string> keys = {{"model", "normal"},
                                                          {"tangential", "tangential"},
                                                          {"cohesion", "cohesion"},
                                                          {"rolling_friction", "rolling"},
                                                          {"surface", "surface"}};
  return keys;
}

std::string family_words(const std::string& category) {
  if (category == "pair") return "pair style";
  if (category == "normal" || category == "tangential" || category == "cohesion" || category == "rolling" ||
      category == "surface")
    return category + " model";
  return category + " style";
}

}  // namespace

bool LiggghtsStyles::has(const std::string& category, const std::string& name) const {
  const auto it = styles.find(category);
  return it != styles.end() && it->second.count(name) > 0;
}

std::string LiggghtsStyles::list(const std::string& category) const {
  std::string out;
  if (const auto it = styles.find(category); it != styles.end())
    for (const auto& s : it->second) out += (out.empty() ? "" : ", ") + s;
  return out;
}

LiggghtsStyles parse_liggghts_help(const std::string& text, const std::string& source) {
  LiggghtsStyles out;
  out.source = source;
  std::istringstream in(text);
  std::string line, category;
  bool first = true;
  while (std::getline(in, line)) {
    if (first && line.find("LIGGGHTS") != std::string::npos) out.version = line;
    first = false;
    const auto start = line.find_first_not_of(" \t");
    if (start == std::string::npos) continue;
    if (line[start] == '*') {
      category = category_of(line.substr(start));
      continue;
    }
    if (category.empty()) continue;
    for (const auto& w : words(line)) out.styles[category].insert(w);
  }
  out.available = out.styles.count("normal") > 0 && out.styles.count("fix") > 0;
  if (!out.available) out.source += ": no style table in its output";
  return out;
}

const LiggghtsStyles& installed_liggghts_styles() {
  static const LiggghtsStyles styles = [] {
    const char* env = std::getenv("GRANEVO_LIGGGHTS");
    const std::string exe = env && *env ? env : "liggghts";
    // -log none: -h would otherwise leave a log.liggghts in the working folder.
    const std::string command = "'" + exe + "' -log none -h </dev/null 2>/dev/null";
    std::string text;
    if (FILE* pipe = ::popen(command.c_str(), "r")) {
      std::array<char, 4096> buffer{};
      std::size_t n = 0;
      while ((n = std::fread(buffer.data(), 1, buffer.size(), pipe)) > 0) text.append(buffer.data(), n);
      ::pclose(pipe);
    }
    const std::string source = exe + " -h";
    if (text.empty()) {
      LiggghtsStyles none;
      none.source = source + ": no output (is the LIGGGHTS executable installed? GRANEVO_LIGGGHTS names another one)";
      return none;
    }
    return parse_liggghts_help(text, source);
  }();
  return styles;
}

std::vector<FragmentModel> fragment_models(const EffectFragment& fragment) {
  std::vector<FragmentModel> out;
  auto add = [&](const std::string& key, const std::string& category, const std::string& name, int line) {
    if (!name.empty() && name.find("{{") == std::string::npos) out.push_back({key, category, name, line});
  };
  for (const auto& s : fragment.settings) {
    if (s.let) continue;
    const auto it = model_keys().find(s.key);
    if (it == model_keys().end() || s.value.find("{{") != std::string::npos) continue;
    const nlohmann::json v = nlohmann::json::parse(s.value, nullptr, false);
    if (v.is_string()) add("#@set " + s.key, it->second, v.get<std::string>(), s.line);
  }
  for (const auto& h : fragment.hooks) {
    std::istringstream in(h.text);
    std::string line;
    for (int n = h.first_line; std::getline(in, line); ++n) {
      const auto w = words(line);
      if (w.empty() || w[0][0] == '#') continue;
      const bool pair = w[0] == "pair_style";
      const bool wall = w[0] == "fix" && w.size() > 3 && w[3] == "wall/gran";
      if (pair && w.size() > 1) add("pair_style", "pair", w[1], n);
      if (!(pair || wall)) continue;
      for (std::size_t k = pair ? 2 : 4; k + 1 < w.size(); ++k)
        if (const auto it = model_keywords().find(w[k]); it != model_keywords().end())
          add(w[0] + " ... " + w[k], it->second, w[k + 1], n);
    }
  }
  return out;
}

void check_fragment_styles(const EffectFragment& fragment, const LiggghtsStyles& styles, std::vector<std::string>& problems) {
  if (!styles.available) return;
  for (const auto& m : fragment_models(fragment)) {
    if (styles.has(m.category, m.name)) continue;
    problems.push_back(fragment.display + ":" + std::to_string(m.line) + ": " + m.key + ": LIGGGHTS " +
                       family_words(m.category) + " '" + m.name + "' is not in this build (" + styles.version + "; " +
                       family_words(m.category) + "s: " + styles.list(m.category) + "; from " + styles.source + ")");
  }
}

}  // namespace granevo::calibration
