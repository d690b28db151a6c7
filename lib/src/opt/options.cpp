#include "granevo/opt/options.hpp"

#include <cmath>

#include "granevo/error.hpp"
#include "json_util.hpp"

namespace granevo::opt {
namespace {

using detail::ObjectReader;
using nlohmann::json;

void require(bool ok, const std::string& where, const std::string& expected, const std::string& got) {
  if (!ok) throw InputError(where, expected, got);
}

void require_finite(double v, const std::string& where) {
  require(std::isfinite(v), where, "must be a finite number", to_message(v));
}

void check_box(const std::vector<double>& box, int dimension, const std::string& where) {
  if (box.empty()) return;
  if (dimension >= 0)
    require(box.size() == 1 || static_cast<int>(box.size()) == dimension, where,
            "must have 1 or " + std::to_string(dimension) + " entries (one per coordinate)",
            std::to_string(box.size()) + " entries");
  for (std::size_t i = 0; i < box.size(); ++i) require_finite(box[i], where + "[" + std::to_string(i) + "]");
}

}  // namespace

int default_lambda(int dimension) { return 4 + static_cast<int>(std::floor(3.0 * std::log(static_cast<double>(dimension)))); }

std::string to_string(Algorithm a) {
  switch (a) {
    case Algorithm::Cmaes: return "cmaes";
    case Algorithm::SimulatedAnnealing: return "simulated-annealing";
    case Algorithm::RandomSearch: return "random-search";
  }
  return "?";
}

std::string to_string(Variant v) {
  switch (v) {
    case Variant::Full: return "full";
    case Variant::Active: return "active";
    case Variant::RankMu: return "rank-mu";
  }
  return "?";
}

std::string to_string(RestartStrategy s) {
  switch (s) {
    case RestartStrategy::None: return "none";
    case RestartStrategy::Ipop: return "ipop";
    case RestartStrategy::Bipop: return "bipop";
  }
  return "?";
}

std::string to_string(RestartStart s) { return s == RestartStart::X0 ? "x0" : "uniform"; }

std::string to_string(NoiseTreatment t) { return t == NoiseTreatment::Lambda ? "lambda" : "sigma"; }

NoiseTreatment parse_noise_treatment(const std::string& name, const std::string& where) {
  if (name == "lambda") return NoiseTreatment::Lambda;
  if (name == "sigma") return NoiseTreatment::Sigma;
  throw InputError(where, "must be one of lambda, sigma", "'" + name + "'");
}

Algorithm parse_algorithm(const std::string& name, const std::string& where) {
  if (name == "cmaes") return Algorithm::Cmaes;
  if (name == "simulated-annealing") return Algorithm::SimulatedAnnealing;
  if (name == "random-search") return Algorithm::RandomSearch;
  throw InputError(where, "must be one of cmaes, simulated-annealing, random-search", "'" + name + "'");
}

Variant parse_variant(const std::string& name, const std::string& where) {
  if (name == "full") return Variant::Full;
  if (name == "active") return Variant::Active;
  if (name == "rank-mu") return Variant::RankMu;
  throw InputError(where, "must be one of full, active, rank-mu", "'" + name + "'");
}

RestartStrategy parse_restart_strategy(const std::string& name, const std::string& where) {
  if (name == "none") return RestartStrategy::None;
  if (name == "ipop") return RestartStrategy::Ipop;
  if (name == "bipop") return RestartStrategy::Bipop;
  throw InputError(where, "must be one of none, ipop, bipop", "'" + name + "'");
}

RestartStart parse_restart_start(const std::string& name, const std::string& where) {
  if (name == "x0") return RestartStart::X0;
  if (name == "uniform") return RestartStart::Uniform;
  throw InputError(where, "must be one of x0, uniform", "'" + name + "'");
}

void Options::validate(int dimension, const std::string& where) const {
  const auto at = [&](const std::string& key) { return where + "." + key; };
  require(std::isfinite(sigma0) && sigma0 > 0.0, at("sigma0"), "must be > 0", to_message(sigma0));
  require(lambda >= 0, at("lambda"), "must be >= 0 (0 = default)", std::to_string(lambda));
  if (algorithm == Algorithm::Cmaes)
    require(lambda == 0 || lambda >= 2, at("lambda"), "must be 0 (default) or >= 2 for CMA-ES", std::to_string(lambda));
  if (algorithm == Algorithm::SimulatedAnnealing)
    require(lambda <= 1, at("lambda"), "must be 0 or 1: simulated annealing evaluates one candidate at a time",
            std::to_string(lambda));

  check_box(lower, dimension, at("lower"));
  check_box(upper, dimension, at("upper"));
  require(lower.empty() == upper.empty(), at(lower.empty() ? "lower" : "upper"),
          "must be given together with " + at(lower.empty() ? "upper" : "lower"), "nothing");
  if (!lower.empty()) {
    const std::size_t k = std::max(lower.size(), upper.size());
    for (std::size_t i = 0; i < k; ++i) {
      const double lo = lower[lower.size() == 1 ? 0 : i], hi = upper[upper.size() == 1 ? 0 : i];
      require(lo < hi, at("upper[" + std::to_string(upper.size() == 1 ? 0 : i) + "]"),
              "must be > lower (" + to_message(lo) + ")", to_message(hi));
    }
  }

  const std::string r = at("restarts");
  require(restarts.max_restarts >= 0, r + ".max_restarts", "must be >= 0", std::to_string(restarts.max_restarts));
  require(std::isfinite(restarts.lambda_factor) && restarts.lambda_factor >= 1.0, r + ".lambda_factor", "must be >= 1",
          to_message(restarts.lambda_factor));
  if (restarts.strategy != RestartStrategy::None)
    require(algorithm == Algorithm::Cmaes, r + ".strategy", "must be none for " + to_string(algorithm),
            "'" + to_string(restarts.strategy) + "'");
  if (restarts.strategy != RestartStrategy::None && restarts.start == RestartStart::Uniform)
    require(!lower.empty(), r + ".start", "uniform needs " + at("lower") + " and " + at("upper"), "'uniform'");

  if (mirrored)
    require(algorithm == Algorithm::Cmaes, at("mirrored"), "mirrored sampling is a CMA-ES option; must be false for " +
            to_string(algorithm), "true");

  const std::string nz = at("noise");
  if (noise.enabled)
    require(algorithm == Algorithm::Cmaes, nz + ".enabled", "noise handling is a CMA-ES option; must be false for " +
            to_string(algorithm), "true");
  require(std::isfinite(noise.reevaluation_ratio) && noise.reevaluation_ratio >= 0.0 && noise.reevaluation_ratio <= 1.0,
          nz + ".reevaluation_ratio", "must be in [0, 1] (0 = default)", to_message(noise.reevaluation_ratio));
  require(std::isfinite(noise.epsilon) && noise.epsilon >= 0.0, nz + ".epsilon", "must be >= 0", to_message(noise.epsilon));
  require(std::isfinite(noise.theta) && noise.theta > 0.0 && noise.theta <= 1.0, nz + ".theta", "must be in (0, 1]",
          to_message(noise.theta));
  require(std::isfinite(noise.cs) && noise.cs > 0.0 && noise.cs <= 1.0, nz + ".cs", "must be in (0, 1]", to_message(noise.cs));
  require(std::isfinite(noise.alpha_sigma) && (noise.alpha_sigma == 0.0 || noise.alpha_sigma >= 1.0),
          nz + ".alpha_sigma", "must be 0 (default) or >= 1", to_message(noise.alpha_sigma));
  require(std::isfinite(noise.alpha_lambda) && (noise.alpha_lambda == 0.0 || noise.alpha_lambda > 1.0),
          nz + ".alpha_lambda", "must be 0 (default) or > 1", to_message(noise.alpha_lambda));
  require(std::isfinite(noise.max_lambda_factor) && noise.max_lambda_factor >= 1.0, nz + ".max_lambda_factor",
          "must be >= 1", to_message(noise.max_lambda_factor));

  const std::string s = at("stop");
  require(stop.max_evaluations >= 0, s + ".max_evaluations", "must be >= 0 (0 = no limit)", std::to_string(stop.max_evaluations));
  require(stop.max_generations >= 0, s + ".max_generations", "must be >= 0 (0 = no limit)", std::to_string(stop.max_generations));
  if (stop.target) require_finite(*stop.target, s + ".target");
  require(std::isfinite(stop.tolfun) && stop.tolfun >= 0.0, s + ".tolfun", "must be >= 0", to_message(stop.tolfun));
  require(std::isfinite(stop.tolx) && stop.tolx >= 0.0, s + ".tolx", "must be >= 0 (0 = 1e-12 sigma0)", to_message(stop.tolx));
  require(stop.tolxup > 1.0, s + ".tolxup", "must be > 1", to_message(stop.tolxup));
  require(stop.max_condition > 1.0, s + ".max_condition", "must be > 1", to_message(stop.max_condition));
  if (algorithm == Algorithm::RandomSearch)
    require(stop.max_evaluations > 0 || stop.max_generations > 0, s + ".max_evaluations",
            "random search needs a budget (max_evaluations or max_generations > 0)", "0");

  const std::string a = at("annealing");
  require(std::isfinite(annealing.t_start) && annealing.t_start >= 0.0, a + ".t_start", "must be >= 0 (0 = automatic)",
          to_message(annealing.t_start));
  require(std::isfinite(annealing.t_end) && annealing.t_end >= 0.0, a + ".t_end", "must be >= 0 (0 = automatic)",
          to_message(annealing.t_end));
  if (annealing.t_start > 0.0 && annealing.t_end > 0.0)
    require(annealing.t_end < annealing.t_start, a + ".t_end", "must be < t_start (" + to_message(annealing.t_start) + ")",
            to_message(annealing.t_end));
  require(annealing.steps >= 0, a + ".steps", "must be >= 0 (0 = stop.max_evaluations)", std::to_string(annealing.steps));
  require(annealing.adapt_interval >= 1, a + ".adapt_interval", "must be >= 1", std::to_string(annealing.adapt_interval));
  if (algorithm == Algorithm::SimulatedAnnealing)
    require(annealing.steps > 0 || stop.max_evaluations > 0, a + ".steps",
            "simulated annealing needs a cooling length (annealing.steps or stop.max_evaluations > 0)", "0");
}

nlohmann::json Options::to_json() const {
  json j;
  j["algorithm"] = to_string(algorithm);
  j["variant"] = to_string(variant);
  j["seed"] = seed;
  j["sigma0"] = sigma0;
  j["lambda"] = lambda;
  j["lower"] = lower;
  j["upper"] = upper;
  j["restarts"] = {{"strategy", to_string(restarts.strategy)},
                   {"max_restarts", restarts.max_restarts},
                   {"lambda_factor", restarts.lambda_factor},
                   {"start", to_string(restarts.start)}};
  j["noise"] = {{"enabled", noise.enabled},
                {"treatment", to_string(noise.treatment)},
                {"reevaluation_ratio", noise.reevaluation_ratio},
                {"epsilon", noise.epsilon},
                {"theta", noise.theta},
                {"cs", noise.cs},
                {"alpha_sigma", noise.alpha_sigma},
                {"alpha_lambda", noise.alpha_lambda},
                {"max_lambda_factor", noise.max_lambda_factor}};
  j["stop"] = {{"max_evaluations", stop.max_evaluations},
               {"max_generations", stop.max_generations},
               {"target", stop.target ? json(*stop.target) : json(nullptr)},
               {"tolfun", stop.tolfun},
               {"tolx", stop.tolx},
               {"tolxup", stop.tolxup},
               {"max_condition", stop.max_condition},
               {"stagnation", stop.stagnation},
               {"no_effect", stop.no_effect}};
  j["annealing"] = {{"t_start", annealing.t_start},
                    {"t_end", annealing.t_end},
                    {"steps", annealing.steps},
                    {"adapt_interval", annealing.adapt_interval}};
  j["cap_condition"] = cap_condition;
  j["mirrored"] = mirrored;
  j["record_history"] = record_history;
  return j;
}

Options Options::from_json(const nlohmann::json& j, const std::string& where) {
  Options o;
  ObjectReader r(j, where);
  std::string name;
  if (r.has("algorithm")) {
    r.get("algorithm", name);
    o.algorithm = parse_algorithm(name, r.path("algorithm"));
  }
  if (r.has("variant")) {
    r.get("variant", name);
    o.variant = parse_variant(name, r.path("variant"));
  }
  r.get("seed", o.seed);
  r.get("sigma0", o.sigma0);
  r.get("lambda", o.lambda);
  r.get("lower", o.lower);
  r.get("upper", o.upper);
  r.get("record_history", o.record_history);
  r.get("cap_condition", o.cap_condition);
  r.get("mirrored", o.mirrored);

  if (r.has("restarts")) {
    const json& v = r.raw("restarts");
    if (v.is_string()) {
      o.restarts.strategy = parse_restart_strategy(v.get<std::string>(), r.path("restarts"));
    } else {
      ObjectReader rr(v, r.path("restarts"));
      if (rr.has("strategy")) {
        rr.get("strategy", name);
        o.restarts.strategy = parse_restart_strategy(name, rr.path("strategy"));
      }
      rr.get("max_restarts", o.restarts.max_restarts);
      rr.get("lambda_factor", o.restarts.lambda_factor);
      if (rr.has("start")) {
        rr.get("start", name);
        o.restarts.start = parse_restart_start(name, rr.path("start"));
      }
      rr.finish();
    }
  }
  if (r.has("noise")) {
    const json& v = r.raw("noise");
    if (v.is_boolean()) {
      o.noise.enabled = v.get<bool>();
    } else {
      ObjectReader rn(v, r.path("noise"));
      rn.get("enabled", o.noise.enabled);
      if (rn.has("treatment")) {
        rn.get("treatment", name);
        o.noise.treatment = parse_noise_treatment(name, rn.path("treatment"));
      }
      rn.get("reevaluation_ratio", o.noise.reevaluation_ratio);
      rn.get("epsilon", o.noise.epsilon);
      rn.get("theta", o.noise.theta);
      rn.get("cs", o.noise.cs);
      rn.get("alpha_sigma", o.noise.alpha_sigma);
      rn.get("alpha_lambda", o.noise.alpha_lambda);
      rn.get("max_lambda_factor", o.noise.max_lambda_factor);
      rn.finish();
    }
  }
  if (r.has("stop")) {
    ObjectReader rs(r.raw("stop"), r.path("stop"));
    rs.get("max_evaluations", o.stop.max_evaluations);
    rs.get("max_generations", o.stop.max_generations);
    rs.get("target", o.stop.target);
    rs.get("tolfun", o.stop.tolfun);
    rs.get("tolx", o.stop.tolx);
    rs.get("tolxup", o.stop.tolxup);
    rs.get("max_condition", o.stop.max_condition);
    rs.get("stagnation", o.stop.stagnation);
    rs.get("no_effect", o.stop.no_effect);
    rs.finish();
  }
  if (r.has("annealing")) {
    ObjectReader ra(r.raw("annealing"), r.path("annealing"));
    ra.get("t_start", o.annealing.t_start);
    ra.get("t_end", o.annealing.t_end);
    ra.get("steps", o.annealing.steps);
    ra.get("adapt_interval", o.annealing.adapt_interval);
    ra.finish();
  }
  r.finish();
  o.validate(-1, where);
  return o;
}

}  // namespace granevo::opt
