#include "granevo/calibration/simulator.hpp"

#include <set>

#include "granevo/error.hpp"

namespace granevo::calibration {

using nlohmann::json;

std::vector<Simulation> ExperimentSimulator::simulate_all(const Dataset& dataset, const ModelSpec& model,
                                                          const std::vector<std::uint64_t>& seeds) {
  std::vector<Simulation> out;
  out.reserve(dataset.experiments.size());
  for (const auto& e : dataset.experiments) out.push_back(simulate(e, model, seeds));
  return out;
}

std::vector<std::vector<Simulation>> ExperimentSimulator::simulate_batch(const Dataset& dataset,
                                                                         const std::vector<SimulationRequest>& requests) {
  std::vector<std::vector<Simulation>> out;
  out.reserve(requests.size());
  for (const auto& r : requests) out.push_back(simulate_all(dataset, r.model, r.seeds));
  return out;
}

std::vector<std::vector<Simulation>> ExperimentSimulator::simulate_models(const Dataset& dataset,
                                                                          const std::vector<ModelSpec>& models,
                                                                          const std::vector<std::uint64_t>& seeds) {
  std::vector<SimulationRequest> requests;
  requests.reserve(models.size());
  for (const auto& m : models) requests.push_back({m, seeds});
  return simulate_batch(dataset, requests);
}

json to_json(const ReplicateReplacement& r) {
  return {{"experiment", r.experiment}, {"seed", r.seed}, {"attempt", r.attempt},
          {"failed_engine_seed", r.failed_engine_seed}, {"reason", r.reason},
          {"engine_seed", r.engine_seed}, {"status", r.ok ? "ok" : "failed"}};
}

json replacements_json(const std::vector<ReplicateReplacement>& replacements) {
  json out = json::array();
  for (const auto& r : replacements) out.push_back(to_json(r));
  return out;
}

std::string replacements_text(const std::vector<ReplicateReplacement>& replacements) {
  std::string out;
  for (const auto& r : replacements)
    out += r.experiment + " replicate " + std::to_string(r.seed) + ": engine seed " + std::to_string(r.failed_engine_seed) +
           " failed (" + r.reason + "); replaced by engine seed " + std::to_string(r.engine_seed) +
           (r.ok ? "" : ", which failed too") + "\n";
  return out;
}

void EvaluationOptions::validate() const {
  if (seeds.empty()) throw InputError("evaluation.seeds", "needs at least one seed", "none");
  if (std::set<std::uint64_t>(seeds.begin(), seeds.end()).size() != seeds.size())
    throw InputError("evaluation.seeds", "must be distinct", std::to_string(seeds.size()) + " seeds with repeats");
  if (min_replicates < 1 || min_replicates > static_cast<int>(seeds.size()))
    throw InputError("evaluation.min_replicates", "must be in [1, number of seeds = " + std::to_string(seeds.size()) + "]",
                     std::to_string(min_replicates));
  comparison.validate();
}

ModelEvaluation evaluate_model(ExperimentSimulator& simulator, const Dataset& dataset, const ModelSpec& model,
                               const EvaluationOptions& options) {
  options.validate();
  return evaluate_simulations(dataset, simulator.simulate_all(dataset, model, options.seeds), options);
}

std::vector<ModelEvaluation> evaluate_models(ExperimentSimulator& simulator, const Dataset& dataset,
                                             const std::vector<EvaluationRequest>& requests) {
  for (const auto& r : requests) r.options.validate();
  std::vector<SimulationRequest> batch;
  batch.reserve(requests.size());
  for (const auto& r : requests) batch.push_back({r.model, r.options.seeds});
  std::vector<ModelEvaluation> out(requests.size());
  std::vector<std::vector<Simulation>> sims;
  try {
    sims = simulator.simulate_batch(dataset, batch);
  } catch (const InputError&) {
    // One model the simulator rejects must not sink the others: find it, and batch the rest.
    std::vector<std::size_t> good;
    for (std::size_t i = 0; i < requests.size(); ++i) {
      try {
        (void)simulator.simulate_batch(dataset, {SimulationRequest{requests[i].model, {}}});
        good.push_back(i);
      } catch (const InputError& e) {
        out[i].message = e.what();
      }
    }
    std::vector<SimulationRequest> rest;
    for (std::size_t i : good) rest.push_back(batch[i]);
    const auto rest_sims = simulator.simulate_batch(dataset, rest);
    sims.assign(requests.size(), {});
    for (std::size_t k = 0; k < good.size() && k < rest_sims.size(); ++k) sims[good[k]] = rest_sims[k];
    for (std::size_t i = 0; i < requests.size(); ++i)
      if (out[i].message.empty()) out[i] = evaluate_simulations(dataset, sims[i], requests[i].options);
    return out;
  }
  for (std::size_t i = 0; i < requests.size(); ++i)
    out[i] = evaluate_simulations(dataset, i < sims.size() ? sims[i] : std::vector<Simulation>{}, requests[i].options);
  return out;
}

std::vector<ModelEvaluation> evaluate_models(ExperimentSimulator& simulator, const Dataset& dataset,
                                             const std::vector<ModelSpec>& models, const EvaluationOptions& options) {
  std::vector<EvaluationRequest> requests;
  requests.reserve(models.size());
  for (const auto& m : models) requests.push_back({m, options});
  return evaluate_models(simulator, dataset, requests);
}

ModelEvaluation evaluate_simulations(const Dataset& dataset, const std::vector<Simulation>& sims,
                                     const EvaluationOptions& options) {
  ModelEvaluation ev;
  if (sims.size() != dataset.experiments.size()) {
    ev.message = "the simulator returned " + std::to_string(sims.size()) + " simulations for " +
                 std::to_string(dataset.experiments.size()) + " experiments";
    return ev;
  }
  std::vector<std::string> problems;
  for (std::size_t i = 0; i < sims.size(); ++i) {
    const auto& e = dataset.experiments[i];
    const auto& sim = sims[i];
    ev.core_seconds += sim.core_seconds;
    ev.failed_replicates += static_cast<int>(sim.failures.size());
    ev.replacements.insert(ev.replacements.end(), sim.replacements.begin(), sim.replacements.end());
    ev.preparation.push_back(sim.preparation);
    if (static_cast<int>(sim.replicates.size()) < options.min_replicates) {
      std::string why = e.id + ": " + std::to_string(sim.replicates.size()) + " of " +
                        std::to_string(options.seeds.size()) + " replicates succeeded, need " +
                        std::to_string(options.min_replicates);
      if (!sim.failures.empty()) why += " (seed " + std::to_string(sim.failures.front().seed) + ": " + sim.failures.front().message + ")";
      problems.push_back(why);
      continue;
    }
    try {
      ev.bands.push_back(make_band(sim.replicates, e.curve.axial_strain));
      ev.replicate_seeds.push_back(sim.seeds);
      if (ev.bands.back().size() == 0) problems.push_back(e.id + ": the simulated curves cover none of the measured strains");
    } catch (const InputError& ex) {
      problems.push_back(e.id + ": " + ex.what());
    }
  }
  if (!problems.empty()) {
    for (const auto& p : problems) ev.message += (ev.message.empty() ? "" : "; ") + p;
    ev.bands.clear();
    ev.replicate_seeds.clear();
    return ev;
  }
  try {
    ev.comparison = compare_dataset(dataset, ev.bands, options.comparison, options.reference_noise.get());
  } catch (const InputError& ex) {
    ev.message = ex.what();
    return ev;
  }
  ev.ok = true;
  return ev;
}

json to_json(const ModelEvaluation& ev) {
  json j = {{"status", ev.ok ? "ok" : "failed"},
            {"message", ev.message},
            {"failed_replicates", ev.failed_replicates},
            {"replaced_replicates", replacements_json(ev.replacements)},
            {"core_seconds", ev.core_seconds}};
  if (ev.ok) j["comparison"] = to_json(ev.comparison);
  json prep = json::array();
  for (const auto& p : ev.preparation) prep.push_back(p ? to_json(*p) : json(nullptr));
  j["preparation"] = prep;
  return j;
}

}  // namespace granevo::calibration
