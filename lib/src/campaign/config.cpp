#include "granevo/campaign/config.hpp"

#include <cmath>
#include <random>

#include "granevo/error.hpp"
#include "granevo/io/json_reader.hpp"

namespace granevo::campaign {

using nlohmann::json;

std::vector<std::string> objective_names() {
  return {"stiffest",      "softest",        "strongest", "weakest",       "densest",
          "loosest",       "most-dilatant",  "least-dilatant", "surrogate-stiffest", "sum-dist",
          "second-moment", "max-sum-dist",   "ring"};
}

std::string objective_list() {
  std::string list;
  for (const auto& n : objective_names()) list += (list.empty() ? "" : ", ") + n;
  return list;
}

Objective parse_objective(const std::string& name, const std::string& where) {
  Objective o;
  o.name = name;
  // DEM quantities: every one comes from the same triaxial run (the ledger keeps them all).
  struct DemQuantity {
    const char* high;  // objective maximising it
    const char* low;   // objective minimising it
    const char* quantity;
    const char* label;
    double scale;
    const char* unit;
    double typical;
    bool full;
  };
  static const DemQuantity dem[] = {
      {"stiffest", "softest", "youngs_modulus_Pa", "Young's modulus (MPa)", 1e-6, " MPa", 5e7, false},
      {"strongest", "weakest", "peak_deviator_Pa", "peak deviator stress (kPa)", 1e-3, " kPa", 1e5, true},
      {"densest", "loosest", "packing_fraction", "packing fraction at the start of shear", 1.0, "", 0.5, false},
      // Compaction positive (as the DEM curve): the most dilatant shape has the lowest value.
      {"least-dilatant", "most-dilatant", "volumetric_strain_at_peak",
       "volumetric strain at peak (%, compaction > 0)", 100.0, " %", 0.01, true},
  };
  for (const auto& q : dem)
    if (name == q.high || name == q.low) {
      o.dem = true;
      o.maximise = name == q.high;
      o.quantity = q.quantity;
      o.quantity_label = q.label;
      o.display_scale = q.scale;
      o.display_unit = q.unit;
      o.typical_scale = q.typical;
      o.needs_full_protocol = q.full;
      return o;
    }
  if (name == "surrogate-stiffest") {
    o.surrogate = true;
    o.maximise = true;
    o.quantity = "surrogate_modulus_Pa";
    o.quantity_label = "surrogate modulus (MPa, noisy test function)";
    o.display_scale = 1e-6;
    o.display_unit = " MPa";
    o.typical_scale = 5e7;
    return o;
  }
  for (const char* geometric : {"sum-dist", "second-moment", "max-sum-dist", "ring"})
    if (name == geometric) {
      o.geometric = geometry::parse_geometric_objective(name);
      o.maximise = name == "max-sum-dist";
      o.quantity = name == "second-moment" ? "second_moment" : name == "ring" ? "ring_objective" : "sum_dist_com";
      o.quantity_label = name == "second-moment" ? "second moment (unit-diameter spheres)"
                         : name == "ring"         ? "ring objective (unit-diameter spheres)"
                                                  : "sum of distances to the COM (unit-diameter spheres)";
      return o;
    }
  throw InputError(where, "must be one of " + objective_list(), "\"" + name + "\"");
}

std::vector<Objective> CampaignConfig::objectives() const {
  std::vector<Objective> out{objective()};
  if (second_objective_name) out.push_back(*second_objective());
  return out;
}

bool CampaignConfig::dem() const {
  for (const auto& o : objectives())
    if (o.dem) return true;
  return false;
}

std::vector<double> CampaignConfig::pareto_scales() const {
  if (pareto.scales) return *pareto.scales;
  std::vector<double> out;
  for (const auto& o : objectives()) out.push_back(o.typical_scale);
  return out;
}

namespace {

/// Configuration files may carry "comment" keys anywhere (commented examples); the sections
/// handed on to other modules get them removed first.
json without_comments(json j) {
  if (j.is_object()) {
    j.erase("comment");
    for (auto& [key, value] : j.items()) value = without_comments(value);
  } else if (j.is_array()) {
    for (auto& value : j) value = without_comments(value);
  }
  return j;
}

}  // namespace

json CampaignConfig::optimizer_options() const {
  json o = optimizer.is_null() ? json::object() : optimizer;
  if (!o.contains("seed")) o["seed"] = seed;
  if (!o.contains("sigma0")) o["sigma0"] = 0.5;
  json& stop = o["stop"];
  if (stop.is_null()) stop = json::object();
  if (budget.max_evaluations > 0) stop["max_evaluations"] = budget.max_evaluations;
  if (budget.max_generations > 0) stop["max_generations"] = budget.max_generations;
  return o;
}

std::vector<double> CampaignConfig::start() const {
  if (initial_angles) return *initial_angles;
  // Directions uniform on the sphere, drawn from the campaign's seed (not the optimiser's
  // stream, so changing optimiser settings keeps the start).
  std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ULL);
  std::uniform_real_distribution<double> u(-1.0, 1.0), a(-M_PI, M_PI);
  std::vector<double> x;
  for (int k = 1; k < n_spheres; ++k) {
    x.push_back(std::acos(u(rng)));
    x.push_back(a(rng));
  }
  return x;
}

json CampaignConfig::to_json() const {
  json j = {{"name", name},
            {"n_spheres", n_spheres},
            {"seed", seed},
            {"optimizer", optimizer},
            {"budget",
             {{"max_evaluations", budget.max_evaluations},
              {"max_generations", budget.max_generations},
              {"max_core_hours", budget.max_core_hours},
              {"max_simulations", budget.max_simulations}}},
            {"fitness",
             {{"replicates", fitness.replicates},
              {"common_random_numbers", fitness.common_random_numbers},
              {"racing",
               {{"enabled", fitness.racing.enabled},
                {"max_replicates", fitness.racing.max_replicates},
                {"confidence_z", fitness.racing.confidence_z},
                {"noise_cv_prior", fitness.racing.noise_cv_prior}}},
              {"surrogate_noise_cv", fitness.surrogate_noise_cv},
              {"surrogate_exponent", fitness.surrogate_exponent}}},
            {"final_stage",
             {{"candidates", final_stage.candidates},
              {"replicates", final_stage.replicates},
              {"include_mean", final_stage.include_mean},
              {"distinct_shape_distance", final_stage.distinct_shape_distance}}},
            {"geometry", {{"snap_gap", geometry.snap_gap}}},
            {"triaxial", triaxial},
            {"outputs", {{"shapes", outputs.shapes}, {"plots", outputs.plots}, {"keep_runs", outputs.keep_runs}}}};
  if (second_objective_name) {
    j["objectives"] = {objective_name, *second_objective_name};
    j["pareto"] = {{"weight", pareto.weight}};
    if (pareto.scales) j["pareto"]["scales"] = *pareto.scales;
  } else {
    j["objective"] = objective_name;
  }
  if (initial_angles) j["initial_angles"] = *initial_angles;
  if (budget.target) j["budget"]["target"] = *budget.target;
  if (fitness.failure_penalty) j["fitness"]["failure_penalty"] = *fitness.failure_penalty;
  return j;
}

CampaignConfig CampaignConfig::from_json(const json& j, const std::string& where) {
  io::JsonReader r(j, where);
  CampaignConfig c;
  (void)r.raw("comment");  // free text, for commented examples
  c.name = r.string("name", c.name);
  // One objective ("objective") or two ("objectives": [first, second], two-objective mode).
  if (r.has("objective") && r.has("objectives"))
    throw InputError(r.path_of("objectives"),
                     "give either \"objective\" (one) or \"objectives\" (two-objective mode), not both",
                     r.raw("objectives").dump());
  if (r.has("objectives")) {
    const json list = r.raw("objectives");
    const std::string at = r.path_of("objectives");
    if (!list.is_array() || list.size() != 2)
      throw InputError(at, "two-objective mode needs exactly two objective names (valid objectives: " + objective_list() + ")",
                       list.dump());
    std::vector<std::string> names;
    for (std::size_t i = 0; i < list.size(); ++i) {
      const std::string item = at + "[" + std::to_string(i) + "]";
      if (!list[i].is_string()) throw InputError(item, "must be an objective name (" + objective_list() + ")", list[i].dump());
      names.push_back(list[i].get<std::string>());
      (void)parse_objective(names.back(), item);
    }
    const Objective first = parse_objective(names[0]), second = parse_objective(names[1]);
    if (first.quantity == second.quantity)
      throw InputError(at, "needs two different quantities (\"" + names[0] + "\" and \"" + names[1] +
                               "\" both measure " + first.quantity + ")", list.dump());
    if ((first.surrogate && second.dem) || (first.dem && second.surrogate))
      throw InputError(at, "cannot mix the surrogate test function with a DEM objective", list.dump());
    c.objective_name = names[0];
    c.second_objective_name = names[1];
  } else {
    if (!r.has("objective"))
      throw InputError(r.path_of("objective"), "is required: one of " + objective_list() +
                                                   " (or \"objectives\": [two of them] for the two-objective mode)",
                       "nothing");
    c.objective_name = r.string("objective");
    (void)parse_objective(c.objective_name, r.path_of("objective"));
  }
  c.n_spheres = static_cast<int>(r.integer("n_spheres", std::nullopt, [](long n) { return n >= 2 && n <= 60; },
                                           "must be an integer in [2, 60]"));
  c.seed = static_cast<std::uint64_t>(r.integer("seed", 1, [](long s) { return s >= 0; }, "must be >= 0"));
  if (r.has("initial_angles")) {
    c.initial_angles = r.numbers("initial_angles");
    if (static_cast<int>(c.initial_angles->size()) != c.dimension())
      throw InputError(r.path_of("initial_angles"),
                       "must hold 2 (n_spheres - 1) = " + std::to_string(c.dimension()) + " angles",
                       std::to_string(c.initial_angles->size()));
  } else {
    (void)r.raw("initial_angles");
  }
  c.optimizer = without_comments(r.raw("optimizer"));
  if (c.optimizer.is_null()) c.optimizer = json::object();
  if (!c.optimizer.is_object()) throw InputError(r.path_of("optimizer"), "must be a JSON object", c.optimizer.dump());

  auto b = r.object("budget");
  (void)b.raw("comment");
  c.budget.max_evaluations = b.integer("max_evaluations", 0, [](long v) { return v >= 0; }, "must be >= 0");
  c.budget.max_generations = b.integer("max_generations", 0, [](long v) { return v >= 0; }, "must be >= 0");
  c.budget.max_core_hours = b.number("max_core_hours", 0.0, [](double v) { return v >= 0; }, "must be >= 0");
  c.budget.max_simulations = b.integer("max_simulations", 0, [](long v) { return v >= 0; }, "must be >= 0");
  if (b.has("target")) c.budget.target = b.number("target");
  else (void)b.raw("target");
  b.finish();
  const json stop = c.optimizer.value("stop", json::object());
  if (c.budget.max_evaluations == 0 && c.budget.max_generations == 0 && c.budget.max_core_hours == 0 &&
      c.budget.max_simulations == 0 &&
      (!stop.is_object() || (!stop.contains("max_evaluations") && !stop.contains("max_generations"))))
    throw InputError(r.path_of("budget"),
                     "needs max_evaluations, max_generations, max_simulations or max_core_hours (a campaign must end)",
                     "none");
  for (const char* key : {"max_evaluations", "max_generations"})
    if (stop.is_object() && stop.contains(key) &&
        ((std::string(key) == "max_evaluations" && c.budget.max_evaluations > 0) ||
         (std::string(key) == "max_generations" && c.budget.max_generations > 0)))
      throw InputError(r.path_of("optimizer.stop." + std::string(key)),
                       "is also set in budget; give it in one place", stop[key].dump());

  auto f = r.object("fitness");
  (void)f.raw("comment");
  c.fitness.replicates = static_cast<int>(
      f.integer("replicates", 1, [](long v) { return v >= 1 && v <= 1000; }, "must be an integer in [1, 1000]"));
  c.fitness.common_random_numbers = f.boolean("common_random_numbers", true);
  if (f.has("failure_penalty")) c.fitness.failure_penalty = f.number("failure_penalty");
  else (void)f.raw("failure_penalty");
  {
    auto rc = f.object("racing");
    (void)rc.raw("comment");
    c.fitness.racing.enabled = rc.boolean("enabled", false);
    c.fitness.racing.max_replicates = static_cast<int>(
        rc.integer("max_replicates", 4, [](long v) { return v >= 1 && v <= 1000; }, "must be an integer in [1, 1000]"));
    c.fitness.racing.confidence_z =
        rc.number("confidence_z", 1.0, [](double v) { return v > 0 && v <= 10; }, "must be in (0, 10]");
    c.fitness.racing.noise_cv_prior =
        rc.number("noise_cv_prior", 0.05, [](double v) { return v > 0 && v < 1; }, "must be in (0, 1)");
    rc.finish();
    if (c.fitness.racing.enabled && c.fitness.racing.max_replicates <= c.fitness.replicates)
      throw InputError(rc.path_of("max_replicates"),
                       "must exceed fitness.replicates (" + std::to_string(c.fitness.replicates) + ") for racing to add any",
                       std::to_string(c.fitness.racing.max_replicates));
  }
  c.fitness.surrogate_noise_cv =
      f.number("surrogate_noise_cv", 0.049, [](double v) { return v >= 0 && v < 1; }, "must be in [0, 1)");
  c.fitness.surrogate_exponent =
      f.number("surrogate_exponent", 3.0, [](double v) { return v >= 0.5 && v <= 6; }, "must be in [0.5, 6]");
  f.finish();

  auto fs = r.object("final_stage");
  (void)fs.raw("comment");
  c.final_stage.candidates = static_cast<int>(
      fs.integer("candidates", 0, [](long v) { return v >= 0 && v <= 100; }, "must be an integer in [0, 100]"));
  c.final_stage.replicates = static_cast<int>(
      fs.integer("replicates", 8, [](long v) { return v >= 2 && v <= 1000; }, "must be an integer in [2, 1000]"));
  c.final_stage.include_mean = fs.boolean("include_mean", true);
  c.final_stage.distinct_shape_distance = fs.number("distinct_shape_distance", 0.02,
                                                    [](double v) { return v >= 0 && v < 1; }, "must be in [0, 1)");
  fs.finish();

  if (r.has("pareto") && !c.second_objective_name)
    throw InputError(r.path_of("pareto"),
                     "applies only to the two-objective mode (\"objectives\": [two of " + objective_list() + "])",
                     r.raw("pareto").dump());
  auto pa = r.object("pareto");
  (void)pa.raw("comment");
  c.pareto.weight = pa.number("weight", 0.5, [](double v) { return v >= 0 && v <= 1; }, "must be in [0, 1]");
  if (pa.has("scales")) {
    c.pareto.scales = pa.numbers("scales");
    if (c.pareto.scales->size() != 2)
      throw InputError(pa.path_of("scales"), "must hold two positive numbers (one per objective)",
                       std::to_string(c.pareto.scales->size()) + " numbers");
    for (std::size_t i = 0; i < 2; ++i)
      if (!((*c.pareto.scales)[i] > 0 && std::isfinite((*c.pareto.scales)[i])))
        throw InputError(pa.path_of("scales") + "[" + std::to_string(i) + "]", "must be > 0",
                         to_message((*c.pareto.scales)[i]));
  } else {
    (void)pa.raw("scales");
  }
  pa.finish();

  auto ge = r.object("geometry");
  (void)ge.raw("comment");
  c.geometry.snap_gap = ge.number("snap_gap", 0.0, [](double v) { return v >= 0 && v <= 0.5; }, "must be in [0, 0.5]");
  ge.finish();

  c.triaxial = without_comments(r.raw("triaxial"));
  if (c.triaxial.is_null()) c.triaxial = json::object();
  if (!c.triaxial.is_object()) throw InputError(r.path_of("triaxial"), "must be a JSON object", c.triaxial.dump());
  if (!c.dem() && !c.triaxial.empty())
    throw InputError(r.path_of("triaxial"),
                     "applies only to the DEM objectives (stiffest, softest, strongest, weakest, densest, loosest, "
                     "most-dilatant, least-dilatant)",
                     "a triaxial section with objective \"" + c.objective_name + "\"");
  // Peak strength and dilatancy need the curve past its peak: the fitness preset stops at
  // 0.3 % strain. An explicit "fitness" preset is refused; without a preset "full" is used.
  for (const auto& o : c.objectives()) {
    if (!o.needs_full_protocol) continue;
    const json preset = c.triaxial.value("preset", json("full"));
    if (preset == "fitness")
      throw InputError(r.path_of("triaxial.preset"),
                       "must be \"full\" for objective \"" + o.name + "\" (" + o.quantity +
                           " needs the curve past its peak; the fitness preset stops at 0.3 % strain)",
                       preset.dump());
    if (!c.triaxial.contains("preset")) c.triaxial["preset"] = "full";
    if (c.triaxial.contains("loading") && c.triaxial["loading"].is_object() &&
        c.triaxial["loading"].contains("final_strain") && c.triaxial["loading"]["final_strain"].is_number() &&
        c.triaxial["loading"]["final_strain"].get<double>() < 0.02)
      throw InputError(r.path_of("triaxial.loading.final_strain"),
                       "must be >= 0.02 for objective \"" + o.name + "\" (the peak must lie inside the test)",
                       c.triaxial["loading"]["final_strain"].dump());
  }

  auto o = r.object("outputs");
  (void)o.raw("comment");
  c.outputs.shapes = o.boolean("shapes", true);
  c.outputs.plots = o.boolean("plots", true);
  c.outputs.keep_runs = o.choice("keep_runs", {"all", "failed", "none"}, "all");
  o.finish();
  r.finish();
  return c;
}

}  // namespace granevo::campaign
