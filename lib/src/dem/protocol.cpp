#include "granevo/dem/protocol.hpp"

#include <algorithm>
#include <cmath>

#include "granevo/error.hpp"
#include "json_fields.hpp"

namespace granevo::dem {

using nlohmann::json;

std::string to_string(ModulusEstimator e) {
  switch (e) {
    case ModulusEstimator::SmallStrainSlope: return "small-strain-slope";
    case ModulusEstimator::InitialSlope: return "initial-slope";
    case ModulusEstimator::Secant: return "secant";
    case ModulusEstimator::Hyperbolic: return "hyperbolic";
    case ModulusEstimator::UnloadReload: return "unload-reload";
  }
  return "?";
}

ModulusEstimator parse_modulus_estimator(const std::string& name, const std::string& where) {
  for (auto e : {ModulusEstimator::SmallStrainSlope, ModulusEstimator::InitialSlope, ModulusEstimator::Secant,
                 ModulusEstimator::Hyperbolic,
                 ModulusEstimator::UnloadReload})
    if (to_string(e) == name) return e;
  throw InputError(where, "must be one of small-strain-slope, initial-slope, secant, hyperbolic, unload-reload",
                   "'" + name + "'");
}

std::string to_string(RateRule r) { return r == RateRule::PlatenSpeed ? "platen-speed" : "strain-rate"; }

RateRule parse_rate_rule(const std::string& name, const std::string& where) {
  if (name == "platen-speed") return RateRule::PlatenSpeed;
  if (name == "strain-rate") return RateRule::StrainRate;
  throw InputError(where, "must be one of platen-speed, strain-rate", "'" + name + "'");
}

const std::vector<std::string>& deck_hooks() {
  static const std::vector<std::string> hooks{"setup", "after_packing", "before_shear", "finish"};
  return hooks;
}

namespace {

void require(bool ok, const std::string& key, const std::string& expected, double value) {
  if (!ok) throw InputError(key, expected, to_message(value));
}
void positive(double v, const std::string& key) { require(std::isfinite(v) && v > 0.0, key, "must be finite and > 0", v); }
void non_negative(double v, const std::string& key) {
  require(std::isfinite(v) && v >= 0.0, key, "must be finite and >= 0", v);
}
void fraction(double v, const std::string& key, bool open_top = false) {
  require(std::isfinite(v) && v > 0.0 && (open_top ? v < 1.0 : v <= 1.0), key,
          open_top ? "must be in (0, 1)" : "must be in (0, 1]", v);
}

// A LIGGGHTS keyword or model name: one token without spaces (or empty where allowed).
void token(const std::string& s, const std::string& key, bool allow_empty) {
  const bool ok = (allow_empty || !s.empty()) &&
                  std::none_of(s.begin(), s.end(), [](char c) { return std::isspace(static_cast<unsigned char>(c)); });
  if (!ok) throw InputError(key, allow_empty ? "must be one word or empty" : "must be one word", "'" + s + "'");
}

json property_to_json(const PropertyValue& v) {
  if (!v.raw.empty()) return {{"raw", v.raw}};
  if (v.grain == v.lateral_wall && v.grain == v.platen) return v.grain;
  return {{"grain", v.grain}, {"lateral_wall", v.lateral_wall}, {"platen", v.platen}};
}

PropertyValue property_from_json(const json& j, const std::string& where) {
  if (j.is_number()) return PropertyValue::all(j.get<double>());
  PropertyValue v;
  detail::ObjectReader r(j, where);
  r.read("raw", v.raw);
  r.read("grain", v.grain);
  r.read("lateral_wall", v.lateral_wall);
  r.read("platen", v.platen);
  r.finish();
  return v;
}

}  // namespace

std::vector<UnloadReloadCycle> UnloadReloadSettings::schedule() const {
  if (!enabled) return {};
  if (!cycles.empty()) return cycles;
  return {UnloadReloadCycle{at_strain, amplitude}};
}

TriaxialProtocol TriaxialProtocol::fitness() {
  TriaxialProtocol p;
  p.loading.final_strain = 0.003;
  p.analysis.hyperbolic_max_strain = 0.003;
  p.analysis.secant_strains = {0.001, 0.0025};
  return p;
}

double TriaxialProtocol::normal_stiffness_N_per_m() const {
  return contact.normal_stiffness_N_per_m ? *contact.normal_stiffness_N_per_m
                                          : 2.0 * M_PI * contact.yield_stress_Pa * particles.sphere_radius_m;
}

double TriaxialProtocol::tangential_stiffness_N_per_m() const {
  return contact.tangential_stiffness_ratio * normal_stiffness_N_per_m();
}

double TriaxialProtocol::sphere_mass_kg() const {
  const double r = particles.sphere_radius_m;
  return particles.density_kg_per_m3 * 4.0 / 3.0 * M_PI * r * r * r;
}

double TriaxialProtocol::damping_Ns_per_m() const {
  return contact.damping_ratio * 2.0 * std::sqrt(normal_stiffness_N_per_m() * sphere_mass_kg() / 2.0);
}

double TriaxialProtocol::timestep() const {
  return numerics.timestep_s ? *numerics.timestep_s
                             : numerics.timestep_fraction * std::sqrt(sphere_mass_kg() / normal_stiffness_N_per_m());
}

double TriaxialProtocol::platen_speed_m_per_s(double sample_height_m) const {
  return loading.strain_rate_per_s *
         (loading.rate_rule == RateRule::PlatenSpeed ? loading.reference_height_m : sample_height_m);
}

double TriaxialProtocol::inertial_number(double sample_height_m) const {
  const double h = sample_height_m > 0 ? sample_height_m : loading.reference_height_m;
  return platen_speed_m_per_s(h) / h * 2.0 * particles.sphere_radius_m *
         std::sqrt(particles.density_kg_per_m3 / loading.confining_pressure_Pa);
}

void TriaxialProtocol::validate(const std::string& where) const {
  const std::string p = where.empty() ? std::string() : where + ".";
  require(particles.count >= 1 && particles.count <= 1000000, p + "particles.count", "must be in [1, 1000000]",
          particles.count);
  positive(particles.sphere_radius_m, p + "particles.sphere_radius_m");
  positive(particles.density_kg_per_m3, p + "particles.density_kg_per_m3");
  if (particles.size_distribution.empty())
    throw InputError(p + "particles.size_distribution", "must list at least one size class", "[]");
  double total = 0.0;
  for (std::size_t i = 0; i < particles.size_distribution.size(); ++i) {
    const auto& c = particles.size_distribution[i];
    const std::string key = p + "particles.size_distribution[" + std::to_string(i) + "]";
    positive(c.scale, key + ".scale");
    positive(c.mass_fraction, key + ".mass_fraction");
    total += c.mass_fraction;
  }
  require(std::abs(total - 1.0) < 1e-6, p + "particles.size_distribution", "mass fractions must add up to 1", total);

  if (!contact.normal_stiffness_N_per_m) positive(contact.yield_stress_Pa, p + "contact.yield_stress_Pa");
  else positive(*contact.normal_stiffness_N_per_m, p + "contact.normal_stiffness_N_per_m");
  non_negative(contact.tangential_stiffness_ratio, p + "contact.tangential_stiffness_ratio");
  non_negative(contact.friction, p + "contact.friction");
  require(std::isfinite(contact.damping_ratio) && contact.damping_ratio >= 0.0 && contact.damping_ratio <= 2.0,
          p + "contact.damping_ratio", "must be in [0, 2]", contact.damping_ratio);
  token(contact.normal_model, p + "contact.normal_model", false);
  token(contact.tangential_model, p + "contact.tangential_model", false);
  token(contact.cohesion_model, p + "contact.cohesion_model", true);
  token(contact.rolling_model, p + "contact.rolling_model", true);
  for (const auto& [name, value] : contact.properties) {
    token(name, p + "contact.properties", false);
    const std::string key = p + "contact.properties." + name;
    if (value.raw.empty())
      for (double v : {value.grain, value.lateral_wall, value.platen})
        require(std::isfinite(v), key, "values must be finite", v);
  }

  require(walls.lateral_plates >= 6 && walls.lateral_plates <= 64, p + "walls.lateral_plates", "must be in [6, 64]",
          walls.lateral_plates);
  non_negative(walls.lateral_friction, p + "walls.lateral_friction");
  non_negative(walls.platen_friction, p + "walls.platen_friction");
  positive(walls.stiffness_factor, p + "walls.stiffness_factor");
  non_negative(walls.damping_factor, p + "walls.damping_factor");

  require(std::isfinite(packing.aspect_ratio) && packing.aspect_ratio >= 0.5 && packing.aspect_ratio <= 4.0,
          p + "packing.aspect_ratio", "must be in [0.5, 4]", packing.aspect_ratio);
  require(std::isfinite(packing.initial_radius_fraction) && packing.initial_radius_fraction >= 0.3 &&
              packing.initial_radius_fraction <= 1.0,
          p + "packing.initial_radius_fraction", "must be in [0.3, 1]", packing.initial_radius_fraction);
  require(std::isfinite(packing.insertion_packing_fraction) && packing.insertion_packing_fraction > 0.0 &&
              packing.insertion_packing_fraction <= 0.45,
          p + "packing.insertion_packing_fraction", "must be in (0, 0.45]", packing.insertion_packing_fraction);
  require(std::isfinite(packing.assumed_packing_fraction) && packing.assumed_packing_fraction >= 0.3 &&
              packing.assumed_packing_fraction <= 0.8,
          p + "packing.assumed_packing_fraction", "must be in [0.3, 0.8]", packing.assumed_packing_fraction);
  require(packing.growth_steps >= 0, p + "packing.growth_steps", "must be >= 0", packing.growth_steps);
  positive(packing.compaction_strain_rate_per_s, p + "packing.compaction_strain_rate_per_s");
  if (packing.friction) non_negative(*packing.friction, p + "packing.friction");
  non_negative(packing.damping_time_s, p + "packing.damping_time_s");
  positive(packing.max_overlap_ratio, p + "packing.max_overlap_ratio");
  require(packing.max_attempts >= 1 && packing.max_attempts <= 20, p + "packing.max_attempts", "must be in [1, 20]",
          packing.max_attempts);

  require(std::isfinite(servo.stability_fraction) && servo.stability_fraction > 0.0 && servo.stability_fraction <= 1.0,
          p + "servo.stability_fraction", "must be in (0, 1]", servo.stability_fraction);
  fraction(servo.handover_fraction, p + "servo.handover_fraction", true);
  require(servo.update_steps >= 10 && servo.update_steps <= 100000, p + "servo.update_steps",
          "must be in [10, 100000]", servo.update_steps);

  fraction(consolidation.stress_tolerance, p + "consolidation.stress_tolerance", true);
  positive(consolidation.speed_tolerance_m_per_s, p + "consolidation.speed_tolerance_m_per_s");
  require(consolidation.hold_checks >= 1, p + "consolidation.hold_checks", "must be >= 1", consolidation.hold_checks);
  positive(consolidation.max_time_s, p + "consolidation.max_time_s");

  positive(loading.confining_pressure_Pa, p + "loading.confining_pressure_Pa");
  positive(loading.strain_rate_per_s, p + "loading.strain_rate_per_s");
  positive(loading.reference_height_m, p + "loading.reference_height_m");
  require(std::isfinite(loading.fast_rate_factor) && loading.fast_rate_factor >= 1.0 && loading.fast_rate_factor <= 100.0,
          p + "loading.fast_rate_factor", "must be in [1, 100]", loading.fast_rate_factor);
  positive(loading.fast_after_strain, p + "loading.fast_after_strain");
  require(std::isfinite(loading.final_strain) && loading.final_strain > 0.0 && loading.final_strain <= 0.3,
          p + "loading.final_strain", "must be in (0, 0.3]", loading.final_strain);
  non_negative(loading.ramp_strain, p + "loading.ramp_strain");
  require(loading.ramp_strain < loading.final_strain, p + "loading.ramp_strain", "must be < loading.final_strain",
          loading.ramp_strain);
  positive(loading.sample_strain, p + "loading.sample_strain");
  require(loading.sample_strain <= loading.final_strain / 10.0, p + "loading.sample_strain",
          "must be <= loading.final_strain / 10", loading.sample_strain);
  {
    const auto& ur = loading.unload_reload;
    const std::string key = p + "loading.unload_reload";
    if (ur.enabled && ur.cycles.empty()) {
      positive(ur.at_strain, key + ".at_strain");
      positive(ur.amplitude, key + ".amplitude");
      require(ur.amplitude < ur.at_strain, key + ".amplitude", "must be < loading.unload_reload.at_strain", ur.amplitude);
      require(ur.at_strain < loading.final_strain, key + ".at_strain", "must be < loading.final_strain", ur.at_strain);
    }
    for (std::size_t i = 0; i < ur.cycles.size(); ++i) {
      const auto& c = ur.cycles[i];
      const std::string at = key + ".cycles[" + std::to_string(i) + "]";
      positive(c.at_strain, at + ".at_strain");
      positive(c.amplitude, at + ".amplitude");
      require(c.amplitude < c.at_strain, at + ".amplitude", "must be < its at_strain", c.amplitude);
      require(c.at_strain < loading.final_strain, at + ".at_strain", "must be < loading.final_strain", c.at_strain);
      if (i > 0)
        require(c.at_strain > ur.cycles[i - 1].at_strain, at + ".at_strain",
                "must be above the previous cycle's at_strain (" + to_message(ur.cycles[i - 1].at_strain) + ")",
                c.at_strain);
    }
  }
  if (loading.stop_after != "shear" && loading.stop_after != "packing")
    throw InputError(p + "loading.stop_after", "must be one of shear, packing", "'" + loading.stop_after + "'");

  positive(analysis.small_strain_window, p + "analysis.small_strain_window");
  require(analysis.small_strain_window <= loading.final_strain, p + "analysis.small_strain_window",
          "must be <= loading.final_strain", analysis.small_strain_window);
  positive(analysis.window_strain, p + "analysis.window_strain");
  require(analysis.window_strain <= loading.final_strain, p + "analysis.window_strain",
          "must be <= loading.final_strain", analysis.window_strain);
  positive(analysis.hyperbolic_max_strain, p + "analysis.hyperbolic_max_strain");
  for (std::size_t i = 0; i < analysis.secant_strains.size(); ++i) {
    const std::string key = p + "analysis.secant_strains[" + std::to_string(i) + "]";
    positive(analysis.secant_strains[i], key);  // beyond loading.final_strain it comes out NaN
  }
  if (analysis.estimator == ModulusEstimator::UnloadReload && loading.unload_reload.schedule().empty())
    throw InputError(p + "analysis.estimator", "unload-reload needs loading.unload_reload.enabled = true",
                     "'unload-reload'");

  if (numerics.timestep_s) positive(*numerics.timestep_s, p + "numerics.timestep_s");
  require(std::isfinite(numerics.timestep_fraction) && numerics.timestep_fraction > 0.0 &&
              numerics.timestep_fraction <= 0.5,
          p + "numerics.timestep_fraction", "must be in (0, 0.5]", numerics.timestep_fraction);
  require(std::isfinite(numerics.neighbor_skin_fraction) && numerics.neighbor_skin_fraction >= 0.05 &&
              numerics.neighbor_skin_fraction <= 2.0,
          p + "numerics.neighbor_skin_fraction", "must be in [0.05, 2]", numerics.neighbor_skin_fraction);
  require(numerics.neighbor_max_per_atom >= 20 && numerics.neighbor_max_per_atom <= 100000,
          p + "numerics.neighbor_max_per_atom", "must be in [20, 100000]", numerics.neighbor_max_per_atom);

  for (std::size_t i = 0; i < deck.fragments.size(); ++i) {
    const auto& hooks = deck_hooks();
    if (std::find(hooks.begin(), hooks.end(), deck.fragments[i].hook) == hooks.end())
      throw InputError(p + "deck.fragments[" + std::to_string(i) + "].hook",
                       "must be one of setup, after_packing, before_shear, finish", "'" + deck.fragments[i].hook + "'");
  }
}

json TriaxialProtocol::to_json() const {
  json sizes = json::array();
  for (const auto& c : particles.size_distribution) sizes.push_back({{"scale", c.scale}, {"mass_fraction", c.mass_fraction}});
  json properties = json::object();
  for (const auto& [name, v] : contact.properties) properties[name] = property_to_json(v);
  json fragments = json::array();
  for (const auto& f : deck.fragments) fragments.push_back({{"hook", f.hook}, {"text", f.text}});
  auto opt = [](const std::optional<double>& v) { return v ? json(*v) : json(nullptr); };
  json cycles = json::array();
  for (const auto& c : loading.unload_reload.cycles) cycles.push_back({{"at_strain", c.at_strain}, {"amplitude", c.amplitude}});
  return {
      {"particles",
       {{"count", particles.count},
        {"sphere_radius_m", particles.sphere_radius_m},
        {"density_kg_per_m3", particles.density_kg_per_m3},
        {"size_distribution", sizes}}},
      {"contact",
       {{"yield_stress_Pa", contact.yield_stress_Pa},
        {"normal_stiffness_N_per_m", opt(contact.normal_stiffness_N_per_m)},
        {"tangential_stiffness_ratio", contact.tangential_stiffness_ratio},
        {"friction", contact.friction},
        {"damping_ratio", contact.damping_ratio},
        {"normal_model", contact.normal_model},
        {"tangential_model", contact.tangential_model},
        {"cohesion_model", contact.cohesion_model},
        {"rolling_model", contact.rolling_model},
        {"model_keywords", contact.model_keywords},
        {"properties", properties}}},
      {"walls",
       {{"lateral_plates", walls.lateral_plates},
        {"lateral_friction", walls.lateral_friction},
        {"platen_friction", walls.platen_friction},
        {"stiffness_factor", walls.stiffness_factor},
        {"damping_factor", walls.damping_factor}}},
      {"packing",
       {{"aspect_ratio", packing.aspect_ratio},
        {"initial_radius_fraction", packing.initial_radius_fraction},
        {"insertion_packing_fraction", packing.insertion_packing_fraction},
        {"assumed_packing_fraction", packing.assumed_packing_fraction},
        {"growth_steps", packing.growth_steps},
        {"compaction_strain_rate_per_s", packing.compaction_strain_rate_per_s},
        {"friction", opt(packing.friction)},
        {"damping_time_s", packing.damping_time_s},
        {"max_overlap_ratio", packing.max_overlap_ratio},
        {"max_attempts", packing.max_attempts}}},
      {"servo",
       {{"stability_fraction", servo.stability_fraction},
        {"handover_fraction", servo.handover_fraction},
        {"update_steps", servo.update_steps}}},
      {"consolidation",
       {{"stress_tolerance", consolidation.stress_tolerance},
        {"speed_tolerance_m_per_s", consolidation.speed_tolerance_m_per_s},
        {"hold_checks", consolidation.hold_checks},
        {"max_time_s", consolidation.max_time_s}}},
      {"loading",
       {{"confining_pressure_Pa", loading.confining_pressure_Pa},
        {"strain_rate_per_s", loading.strain_rate_per_s},
        {"rate_rule", to_string(loading.rate_rule)},
        {"reference_height_m", loading.reference_height_m},
        {"fast_rate_factor", loading.fast_rate_factor},
        {"fast_after_strain", loading.fast_after_strain},
        {"final_strain", loading.final_strain},
        {"ramp_strain", loading.ramp_strain},
        {"sample_strain", loading.sample_strain},
        {"unload_reload",
         {{"enabled", loading.unload_reload.enabled},
          {"at_strain", loading.unload_reload.at_strain},
          {"amplitude", loading.unload_reload.amplitude},
          {"cycles", cycles}}},
        {"stop_after", loading.stop_after}}},
      {"analysis",
       {{"estimator", to_string(analysis.estimator)},
        {"small_strain_window", analysis.small_strain_window},
        {"window_strain", analysis.window_strain},
        {"hyperbolic_max_strain", analysis.hyperbolic_max_strain},
        {"secant_strains", analysis.secant_strains}}},
      {"numerics",
       {{"timestep_s", opt(numerics.timestep_s)},
        {"timestep_fraction", numerics.timestep_fraction},
        {"neighbor_skin_fraction", numerics.neighbor_skin_fraction},
        {"neighbor_max_per_atom", numerics.neighbor_max_per_atom}}},
      {"deck", {{"template_path", deck.template_path}, {"fragments", fragments}}},
  };
}

TriaxialProtocol TriaxialProtocol::from_json(const json& j, const std::string& where) {
  TriaxialProtocol p;
  detail::ObjectReader r(j, where);
  r.object("particles", [&](detail::ObjectReader& s) {
    s.read("count", p.particles.count);
    s.read("sphere_radius_m", p.particles.sphere_radius_m);
    s.read("density_kg_per_m3", p.particles.density_kg_per_m3);
    if (const json* sizes = s.find("size_distribution")) {
      if (!sizes->is_array()) throw InputError(s.path("size_distribution"), "must be an array", sizes->dump());
      p.particles.size_distribution.clear();
      for (std::size_t i = 0; i < sizes->size(); ++i) {
        SizeClass c;
        detail::ObjectReader e((*sizes)[i], s.path("size_distribution") + "[" + std::to_string(i) + "]");
        e.read("scale", c.scale);
        e.read("mass_fraction", c.mass_fraction);
        e.finish();
        p.particles.size_distribution.push_back(c);
      }
    }
  });
  r.object("contact", [&](detail::ObjectReader& s) {
    s.read("yield_stress_Pa", p.contact.yield_stress_Pa);
    s.read("normal_stiffness_N_per_m", p.contact.normal_stiffness_N_per_m);
    s.read("tangential_stiffness_ratio", p.contact.tangential_stiffness_ratio);
    s.read("friction", p.contact.friction);
    s.read("damping_ratio", p.contact.damping_ratio);
    s.read("normal_model", p.contact.normal_model);
    s.read("tangential_model", p.contact.tangential_model);
    s.read("cohesion_model", p.contact.cohesion_model);
    s.read("rolling_model", p.contact.rolling_model);
    s.read("model_keywords", p.contact.model_keywords);
    if (const json* props = s.find("properties")) {
      if (!props->is_object()) throw InputError(s.path("properties"), "must be an object", props->dump());
      for (const auto& [name, value] : props->items())
        p.contact.properties[name] = property_from_json(value, s.path("properties") + "." + name);
    }
  });
  r.object("walls", [&](detail::ObjectReader& s) {
    s.read("lateral_plates", p.walls.lateral_plates);
    s.read("lateral_friction", p.walls.lateral_friction);
    s.read("platen_friction", p.walls.platen_friction);
    s.read("stiffness_factor", p.walls.stiffness_factor);
    s.read("damping_factor", p.walls.damping_factor);
  });
  r.object("packing", [&](detail::ObjectReader& s) {
    s.read("aspect_ratio", p.packing.aspect_ratio);
    s.read("initial_radius_fraction", p.packing.initial_radius_fraction);
    s.read("insertion_packing_fraction", p.packing.insertion_packing_fraction);
    s.read("assumed_packing_fraction", p.packing.assumed_packing_fraction);
    s.read("growth_steps", p.packing.growth_steps);
    s.read("compaction_strain_rate_per_s", p.packing.compaction_strain_rate_per_s);
    s.read("friction", p.packing.friction);
    s.read("damping_time_s", p.packing.damping_time_s);
    s.read("max_overlap_ratio", p.packing.max_overlap_ratio);
    s.read("max_attempts", p.packing.max_attempts);
  });
  r.object("servo", [&](detail::ObjectReader& s) {
    s.read("stability_fraction", p.servo.stability_fraction);
    s.read("handover_fraction", p.servo.handover_fraction);
    s.read("update_steps", p.servo.update_steps);
  });
  r.object("consolidation", [&](detail::ObjectReader& s) {
    s.read("stress_tolerance", p.consolidation.stress_tolerance);
    s.read("speed_tolerance_m_per_s", p.consolidation.speed_tolerance_m_per_s);
    s.read("hold_checks", p.consolidation.hold_checks);
    s.read("max_time_s", p.consolidation.max_time_s);
  });
  r.object("loading", [&](detail::ObjectReader& s) {
    s.read("confining_pressure_Pa", p.loading.confining_pressure_Pa);
    s.read("strain_rate_per_s", p.loading.strain_rate_per_s);
    std::string rule = to_string(p.loading.rate_rule);
    s.read("rate_rule", rule);
    p.loading.rate_rule = parse_rate_rule(rule, s.path("rate_rule"));
    s.read("reference_height_m", p.loading.reference_height_m);
    s.read("fast_rate_factor", p.loading.fast_rate_factor);
    s.read("fast_after_strain", p.loading.fast_after_strain);
    s.read("final_strain", p.loading.final_strain);
    s.read("ramp_strain", p.loading.ramp_strain);
    s.read("sample_strain", p.loading.sample_strain);
    s.object("unload_reload", [&](detail::ObjectReader& u) {
      auto& ur = p.loading.unload_reload;
      u.read("enabled", ur.enabled);
      u.read("at_strain", ur.at_strain);
      u.read("amplitude", ur.amplitude);
      const bool enabled_given = u.has("enabled");
      if (const json* list = u.find("cycles")) {
        if (!list->is_array()) throw InputError(u.path("cycles"), "must be an array of {at_strain, amplitude}", list->dump());
        ur.cycles.clear();
        for (std::size_t i = 0; i < list->size(); ++i) {
          UnloadReloadCycle c;
          detail::ObjectReader e((*list)[i], u.path("cycles") + "[" + std::to_string(i) + "]");
          e.read("at_strain", c.at_strain);
          e.read("amplitude", c.amplitude);
          e.finish();
          ur.cycles.push_back(c);
        }
        // A list of cycles switches them on unless "enabled" says otherwise.
        if (!enabled_given && !ur.cycles.empty()) ur.enabled = true;
      }
    });
    s.read("stop_after", p.loading.stop_after);
  });
  r.object("analysis", [&](detail::ObjectReader& s) {
    std::string estimator = to_string(p.analysis.estimator);
    s.read("estimator", estimator);
    p.analysis.estimator = parse_modulus_estimator(estimator, s.path("estimator"));
    s.read("small_strain_window", p.analysis.small_strain_window);
    s.read("window_strain", p.analysis.window_strain);
    s.read("hyperbolic_max_strain", p.analysis.hyperbolic_max_strain);
    s.read("secant_strains", p.analysis.secant_strains);
  });
  r.object("numerics", [&](detail::ObjectReader& s) {
    s.read("timestep_s", p.numerics.timestep_s);
    s.read("timestep_fraction", p.numerics.timestep_fraction);
    s.read("neighbor_skin_fraction", p.numerics.neighbor_skin_fraction);
    s.read("neighbor_max_per_atom", p.numerics.neighbor_max_per_atom);
  });
  r.object("deck", [&](detail::ObjectReader& s) {
    s.read("template_path", p.deck.template_path);
    if (const json* frags = s.find("fragments")) {
      if (!frags->is_array()) throw InputError(s.path("fragments"), "must be an array", frags->dump());
      for (std::size_t i = 0; i < frags->size(); ++i) {
        DeckFragment f;
        detail::ObjectReader e((*frags)[i], s.path("fragments") + "[" + std::to_string(i) + "]");
        e.read("hook", f.hook);
        e.read("text", f.text);
        e.finish();
        p.deck.fragments.push_back(f);
      }
    }
  });
  r.finish();
  p.validate(where);
  return p;
}

}  // namespace granevo::dem
