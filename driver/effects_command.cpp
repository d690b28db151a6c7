// `granevo effects`: the effect library (built-in and --effects folders) as compare, diagnose
// and calibrate will load it: every check of EffectLibrary::load runs first (descriptions,
// fragments, hooks, parameter limits, and the LIGGGHTS models against the installed build).
#include <algorithm>
#include <iostream>
#include <sstream>

#include "commands.hpp"
#include "granevo/calibration/effect_fragment.hpp"
#include "granevo/calibration/effect_styles.hpp"
#include "granevo/calibration/liggghts_simulator.hpp"
#include "granevo/dem/protocol.hpp"
#include "granevo/error.hpp"
#include "granevo/geometry/shapes.hpp"
#include "granevo/io/files.hpp"

namespace granevo::driver {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using namespace granevo::calibration;

struct EffectsArgs {
  std::vector<std::string> effects_dirs;
  bool json = false;
  // --protocol-for: the triaxial protocol the LIGGGHTS simulator would run for one experiment.
  std::string protocol_for;
  std::string shape = "tri";
  double sphere_radius_m = 0.0025;
  int particles = 64;
  double pressure_Pa = 85e3;
  double strain_rate_per_s = 1.0;
  double final_strain = 0.02;
};

// The protocol compare / diagnose / calibrate run for an experiment under MODEL (effects
// applied), as JSON that `granevo triaxial --protocol` reads: for checking what a fragment does.
void print_protocol_for(const EffectsArgs& args, const EffectLibrary& library) {
  if (!fs::is_regular_file(args.protocol_for))
    throw InputError("--protocol-for", "must be a model JSON file", "'" + args.protocol_for + "'");
  if (!(args.final_strain > 0.0 && args.final_strain < 0.3))
    throw InputError("--final-strain", "must be in (0, 0.3)", to_message(args.final_strain));
  const ModelSpec model = model_from_json(io::read_json(args.protocol_for), args.protocol_for);
  Experiment e;
  e.id = "protocol_for";
  e.shape = geometry::build_cluster(geometry::named_shape(args.shape), args.sphere_radius_m);
  e.n_particles = args.particles;
  e.confining_pressure_Pa = args.pressure_Pa;
  e.strain_rate_per_s = args.strain_rate_per_s;
  e.curve.axial_strain = {0.0, args.final_strain};
  e.curve.axial_stress_Pa = {args.pressure_Pa, args.pressure_Pa};
  LiggghtsSimulatorOptions o;
  o.work_dir = fs::temp_directory_path() / "granevo_protocol_for";  // nothing is run
  const LiggghtsSimulator sim(library, o);
  std::cout << sim.protocol_for(e, model).to_json().dump(2) << '\n';
}

// The first sentence of a description (the one-line summary).
std::string summary(const std::string& text) {
  std::size_t end = 0;
  while ((end = text.find(". ", end)) != std::string::npos) {
    // Skip abbreviations such as "e.g. " and "i.e. ".
    if (end >= 3 && (text.compare(end - 3, 3, "e.g") == 0 || text.compare(end - 3, 3, "i.e") == 0 || text.compare(end - 3, 3, " al") == 0)) {
      end += 2;
      continue;
    }
    return text.substr(0, end + 1);
  }
  return text;
}

std::string number(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

std::string limits_text(const json& p) {
  if (!p.contains("limits")) return "";
  const json& l = p["limits"];
  return "; physical limits [" + (l[0].is_number() ? number(l[0].get<double>()) : std::string("-inf")) + ", " +
         (l[1].is_number() ? number(l[1].get<double>()) : std::string("inf")) + "]";
}

json parameter_json(const EffectParameter& p, const EffectParameter& bound, bool constant) {
  json j = {{"name", p.name},   {"unit", p.unit},   {"description", p.description},
            {"lower", p.lower}, {"upper", p.upper}, {"default", p.default_value}};
  if (!constant) {
    j["scale"] = p.scale == ParameterScale::Log ? "log" : "lin";
    j["off"] = bound.default_value;  // the off value in the stock protocol
  }
  if (!p.default_from.empty()) j["default_from"] = p.default_from;
  if (p.limit_min || p.limit_max)
    j["limits"] = {p.limit_min ? json(*p.limit_min) : json(nullptr), p.limit_max ? json(*p.limit_max) : json(nullptr)};
  return j;
}

void run_effects(const EffectsArgs& args) {
  for (const auto& d : args.effects_dirs)
    if (!fs::is_directory(d)) throw InputError("--effects", "must be a folder of effect descriptions", "'" + d + "'");
  std::vector<fs::path> user(args.effects_dirs.begin(), args.effects_dirs.end());
  const EffectLibrary library = load_effect_library(user);  // every check; throws EffectError listing all problems
  if (!args.protocol_for.empty()) {
    print_protocol_for(args, library);
    return;
  }
  const EffectLibrary stock = bind_protocol_defaults(library, dem::TriaxialProtocol().to_json());
  const LiggghtsStyles& styles = installed_liggghts_styles();
  const fs::path builtin = fs::weakly_canonical(builtin_effects_folder());

  json effects = json::array();
  int n_builtin = 0;
  for (const auto& e : library.effects()) {
    const EffectFragment fragment = load_fragment(e);
    const bool is_builtin = fs::weakly_canonical(e.folder) == builtin;
    n_builtin += is_builtin ? 1 : 0;
    json params = json::array(), constants = json::array(), hooks = json::array(), models = json::array();
    const EffectDescription& bound = stock.get(e.name);
    for (std::size_t i = 0; i < e.parameters.size(); ++i) params.push_back(parameter_json(e.parameters[i], bound.parameters[i], false));
    for (const auto& c : e.constants) constants.push_back(parameter_json(c, c, true));
    for (const auto& h : fragment.hooks)
      if (std::find(hooks.begin(), hooks.end(), json(h.hook)) == hooks.end()) hooks.push_back(h.hook);
    for (const auto& m : fragment_models(fragment)) models.push_back({{"family", m.category}, {"name", m.name}});
    effects.push_back({{"name", e.name},
                       {"builtin", is_builtin},
                       {"source", (e.folder / (e.name + ".json")).string()},
                       {"fragment", e.fragment_path().string()},
                       {"summary", summary(e.description)},
                       {"description", e.description},
                       {"parameters", params},
                       {"constants", constants},
                       {"signatures", e.signatures},
                       {"hooks", hooks},
                       {"touches", e.touches},
                       {"liggghts_models", models},
                       {"notes", e.notes}});
  }
  const json style_json = {{"checked", styles.available}, {"source", styles.source}, {"version", styles.version}};
  if (args.json) {
    std::cout << json({{"effects", effects},
                       {"count", effects.size()},
                       {"builtin", n_builtin},
                       {"user", static_cast<int>(effects.size()) - n_builtin},
                       {"liggghts_styles", style_json}})
                     .dump(2)
              << '\n';
    return;
  }
  std::cout << "granevo effect library: " << effects.size() << " effects (" << n_builtin << " built-in, "
            << effects.size() - n_builtin << " from --effects)\n";
  std::cout << "LIGGGHTS models checked against " << (styles.available ? styles.version + " (" + styles.source + ")"
                                                                        : "nothing: " + styles.source)
            << "\n";
  for (const auto& e : effects) {
    std::cout << "\n" << e["name"].get<std::string>() << (e["builtin"].get<bool>() ? "  [built-in] " : "  [user] ")
              << e["source"].get<std::string>() << "\n  " << e["summary"].get<std::string>() << "\n";
    if (e["parameters"].empty()) std::cout << "  parameters: none (a switch)\n";
    for (const auto& p : e["parameters"]) {
      std::cout << "  parameter " << p["name"].get<std::string>() << " [" << p["unit"].get<std::string>()
                << "]: off " << number(p["off"].get<double>())
                << (p.contains("default_from") ? " (= " + p["default_from"].get<std::string>() + ")" : "") << "; bounds "
                << number(p["lower"].get<double>()) << " to " << number(p["upper"].get<double>()) << ", "
                << p["scale"].get<std::string>() << " scale" << limits_text(p) << "\n";
    }
    for (const auto& c : e["constants"])
      std::cout << "  constant " << c["name"].get<std::string>() << " [" << c["unit"].get<std::string>() << "]: "
                << number(c["default"].get<double>()) << " unless the model sets it (valid " << number(c["lower"].get<double>())
                << " to " << number(c["upper"].get<double>()) << limits_text(c) << ")\n";
    auto joined = [](const json& a) {
      std::string s;
      for (const auto& x : a) s += (s.empty() ? "" : ", ") + x.get<std::string>();
      return s.empty() ? std::string("none") : s;
    };
    std::string models;
    for (const auto& m : e["liggghts_models"])
      models += (models.empty() ? "" : ", ") + m["family"].get<std::string>() + " " + m["name"].get<std::string>();
    std::cout << "  signatures: " << joined(e["signatures"]) << "\n  hooks: " << joined(e["hooks"])
              << "\n  touches: " << joined(e["touches"]) << "\n  LIGGGHTS models: " << (models.empty() ? "none" : models)
              << "\n";
  }
}

}  // namespace

void add_effects_command(CLI::App& app) {
  auto args = std::make_shared<EffectsArgs>();
  CLI::App* cmd = app.add_subcommand(
      "effects", "List the effect library (built-in and --effects folders) after checking every effect as compare, "
                 "diagnose and calibrate would");
  cmd->add_option("--effects", args->effects_dirs, "A folder of your own effects (JSON + fragment; repeatable)");
  cmd->add_flag("--json", args->json, "Print JSON for tools (effects: name, parameters, constants, signatures, hooks, ...)");
  cmd->add_option("--protocol-for", args->protocol_for,
                  "Print the triaxial protocol (JSON for `granevo triaxial --protocol`) that the simulator runs for a model "
                  "{\"protocol\": ..., \"effects\": [...]} and the experiment given by the options below");
  cmd->add_option("--shape", args->shape, "with --protocol-for: a named shape (default tri)");
  cmd->add_option("--sphere-radius", args->sphere_radius_m, "with --protocol-for: sphere radius in m (default 0.0025)");
  cmd->add_option("--particles", args->particles, "with --protocol-for: clumps (default 64)");
  cmd->add_option("--confining-pressure", args->pressure_Pa, "with --protocol-for: Pa (default 85000)");
  cmd->add_option("--strain-rate", args->strain_rate_per_s, "with --protocol-for: 1/s (default 1)");
  cmd->add_option("--final-strain", args->final_strain, "with --protocol-for: last measured strain (default 0.02)");
  cmd->callback([args] { run_effects(*args); });
}

}  // namespace granevo::driver
