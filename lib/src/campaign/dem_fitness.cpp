// The triaxial-modulus fitness: one task = one packing seed of one candidate shape, run in an
// isolated LIGGGHTS worker so a candidate that crashes the engine is a failed status.
#include <cmath>

#include "granevo/campaign/campaign.hpp"
#include "granevo/error.hpp"

#ifdef GRANEVO_CAMPAIGN_WITH_DEM
#include "granevo/dem/triaxial.hpp"
#include "granevo/geometry/cluster.hpp"
#include "granevo/runs/triaxial_job.hpp"
#endif

namespace granevo::campaign {

#ifdef GRANEVO_CAMPAIGN_WITH_DEM
namespace {

class DemFitness : public Fitness {
public:
  DemFitness(dem::TriaxialProtocol protocol, std::filesystem::path runs_dir, double timeout_s)
      : protocol_(std::move(protocol)), runs_dir_(std::move(runs_dir)), timeout_s_(timeout_s) {}

  [[nodiscard]] TaskResult evaluate(const Task& task) const override {
    TaskResult r;
    r.id = task.id;
    r.run_dir = (runs_dir_ / task.id).string();
    try {
      const auto bp = geometry::Blueprint::from_angles(task.x);
      const dem::Particle particle(geometry::build_cluster(bp, protocol_.particles.sphere_radius_m));
      // The run service's one triaxial job (an isolated LIGGGHTS worker), like every DEM run.
      const dem::TriaxialResult result = runs::execute({particle, protocol_, task.seed, runs_dir_ / task.id, timeout_s_, {}, true});
      r.ok = result.ok() && std::isfinite(result.youngs_modulus_Pa);
      r.value = result.youngs_modulus_Pa;
      r.message = result.ok() && !r.ok ? "the modulus estimator gave no finite value" : result.message;
      r.core_seconds = result.core_seconds;
      r.wall_seconds = result.wall_seconds;
      // Every quantity a campaign objective can name comes from this one run (config.cpp,
      // parse_objective); the value stays the modulus.
      double dilatancy = NAN, peak = NAN;
      bool peak_at_end = false;
      const auto& curve = result.curve;
      if (curve.size() > 0 && curve.volumetric_strain.size() == curve.size()) {
        std::size_t at = 0;
        for (std::size_t i = 0; i < curve.size(); ++i)
          if (curve.axial_stress_Pa[i] - curve.lateral_stress_Pa[i] > curve.axial_stress_Pa[at] - curve.lateral_stress_Pa[at])
            at = i;
        peak = curve.axial_stress_Pa[at] - curve.lateral_stress_Pa[at];
        dilatancy = curve.volumetric_strain[at];
        peak_at_end = at + 1 >= curve.size();
      }
      r.details = {{"estimator", result.estimator},
                   {"youngs_modulus_Pa", result.youngs_modulus_Pa},
                   {"peak_deviator_Pa", std::isfinite(peak) ? peak : result.figures.peak_deviator_Pa},
                   {"strain_at_peak", result.figures.strain_at_peak},
                   {"volumetric_strain_at_peak", dilatancy},
                   {"peak_at_end_of_test", peak_at_end},
                   {"final_strain", curve.size() ? curve.axial_strain.back() : NAN},
                   {"final_volumetric_strain", result.figures.final_volumetric_strain},
                   {"secant_0_25_Pa", result.secant_0_25_Pa},
                   {"secant_0_5_Pa", result.secant_0_5_Pa},
                   {"confining_pressure_measured_Pa", result.confining_pressure_measured_Pa},
                   {"packing_fraction", result.packing_fraction},
                   {"max_overlap_ratio", result.max_overlap_ratio},
                   {"packing_attempts", result.packing_attempts},
                   {"inertial_number", result.inertial_number},
                   {"log", result.log_path}};
      for (auto& [key, value] : r.details.items())
        if (value.is_number_float() && !std::isfinite(value.get<double>())) value = nullptr;
    } catch (const std::exception& e) {  // bad input caught before LIGGGHTS ran
      r.ok = false;
      r.message = e.what();
    }
    return r;
  }

  [[nodiscard]] nlohmann::json describe() const override {
    return {{"kind", "triaxial"}, {"protocol", protocol_.to_json()}};
  }

private:
  dem::TriaxialProtocol protocol_;
  std::filesystem::path runs_dir_;
  double timeout_s_;
};

}  // namespace
#endif

std::unique_ptr<Fitness> make_dem_fitness(const CampaignConfig& config, const std::filesystem::path& dir) {
#ifdef GRANEVO_CAMPAIGN_WITH_DEM
  nlohmann::json section = config.triaxial;
  double timeout_s = 0.0;
  if (section.contains("timeout_s")) {
    const auto& t = section["timeout_s"];
    if (!t.is_number() || t.get<double>() < 0)
      throw InputError("triaxial.timeout_s", "must be a number of seconds >= 0 (0: no limit)", t.dump());
    timeout_s = t.get<double>();
    section.erase("timeout_s");
  }
  // The settings the user gives go over a preset: "fitness" (the default: the small-strain
  // protocol that stops at 0.3 % strain, docs/triaxial.md) or "full" (the 4 % test).
  std::string preset = "fitness";
  if (section.contains("preset")) {
    const auto& v = section["preset"];
    if (!v.is_string() || (v != "fitness" && v != "full"))
      throw InputError("triaxial.preset", "must be \"fitness\" or \"full\"", v.dump());
    preset = v.get<std::string>();
    section.erase("preset");
  }
  nlohmann::json j = (preset == "fitness" ? dem::TriaxialProtocol::fitness() : dem::TriaxialProtocol()).to_json();
  j.merge_patch(section);
  auto protocol = dem::TriaxialProtocol::from_json(j, "triaxial");
  return std::make_unique<DemFitness>(std::move(protocol), dir / "runs", timeout_s);
#else
  (void)dir;
  throw InputError("objective", "needs granevo's DEM engine, which this build lacks", config.objective_name);
#endif
}

}  // namespace granevo::campaign
