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
  ModelEvaluation ev;
  const std::vector<Simulation> sims = simulator.simulate_all(dataset, model, options.seeds);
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
      if (ev.bands.back().size() == 0) problems.push_back(e.id + ": the simulated curves cover none of the measured strains");
    } catch (const InputError& ex) {
      problems.push_back(e.id + ": " + ex.what());
    }
  }
  if (!problems.empty()) {
    for (const auto& p : problems) ev.message += (ev.message.empty() ? "" : "; ") + p;
    ev.bands.clear();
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
            {"core_seconds", ev.core_seconds}};
  if (ev.ok) j["comparison"] = to_json(ev.comparison);
  json prep = json::array();
  for (const auto& p : ev.preparation) prep.push_back(p ? to_json(*p) : json(nullptr));
  j["preparation"] = prep;
  return j;
}

}  // namespace granevo::calibration
