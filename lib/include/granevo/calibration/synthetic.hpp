#pragma once
/// Synthetic measurements: a dataset produced by a simulator under a chosen model (for
/// instance the base model with one hidden effect switched on), sampled like a lab test on a
/// strain grid, with Gaussian measurement noise. Used by the hidden-effect tests, the
/// benchmark and the example dataset, and by users to check before measuring whether an
/// effect could be told apart at all.
///   SyntheticSpec spec = synthetic_spec_from_json(io::read_json("spec.json"));
///   Dataset d = synthesize_dataset(simulator, spec);
///   write_dataset("out/synthetic", d);
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "granevo/calibration/dataset.hpp"
#include "granevo/calibration/effect.hpp"
#include "granevo/calibration/simulator.hpp"

namespace granevo::calibration {

/// A planned unload-reload cycle: the platen reverses at `at_strain` and backs off by
/// `amplitude` before reloading (the engine's loading.unload_reload).
struct PlannedCycle {
  double at_strain = 0.003;
  double amplitude = 0.0005;
};

struct SyntheticExperiment {
  std::string id;
  geometry::Cluster shape;  ///< metres
  std::optional<std::vector<double>> angles;
  double confining_pressure_Pa = 85e3;
  int n_particles = 100;
  double strain_rate_per_s = 1.0;
  double final_strain = 0.03;  ///< last "measured" strain
  std::vector<PlannedCycle> unload_reload;  ///< at most one (what the engine performs today)
};

struct MeasurementSpec {
  double strain_step = 5e-4;         ///< readings every this much strain, from 0 to final_strain
  double stress_noise_Pa = 0.0;      ///< one-sigma noise of each axial stress reading (written as stress_uncertainty_Pa)
  double volumetric_noise = 0.0;     ///< one-sigma noise of each volumetric reading
  bool volumetric_strain = true;     ///< measure volumetric strain
  std::uint64_t seed = 1000;         ///< first packing seed of the "lab" samples (keep clear of the simulation's seeds)
  int samples = 1;                   ///< each curve is the mean of this many packings (compare with --measured-sample-factor 1/samples)
  std::uint64_t noise_seed = 7;      ///< measurement noise draws
  /// Record each sample's initial packing fraction (the mean over the samples averaged, plus
  /// Gaussian noise of sd packing_fraction_uncertainty, which is written as its uncertainty).
  bool initial_packing_fraction = false;
  double packing_fraction_uncertainty = 0.002;
  /// Readings along an unload-reload cycle every this much strain (0: strain_step / 5).
  double cycle_strain_step = 0.0;
  void validate() const;
};

struct SyntheticSpec {
  std::string name = "synthetic";
  std::string description;
  ModelSpec model;  ///< the "truth" that generated the data
  std::vector<SyntheticExperiment> experiments;
  MeasurementSpec measurement;
};

/// {"name", "description", "model": {...}, "experiments": [{"id", "shape": "tri" (a named
/// shape) or {"sphere_radius_m", "centers_m" | "angles"}, "sphere_radius_m" (for a named
/// shape, default 0.0025), "confining_pressure_Pa", "n_particles", "strain_rate_per_s",
/// "final_strain", "unload_reload": [{"at_strain", "amplitude"}]}], "measurement": {...,
/// "initial_packing_fraction": bool, "packing_fraction_uncertainty", "cycle_strain_step"}}.
/// The model may prepare its packings differently from the model under test (e.g.
/// "model": {"protocol": {"packing": {"friction": 0.25}}}). Unknown keys and bad values
/// throw InputError naming the key path.
[[nodiscard]] SyntheticSpec synthetic_spec_from_json(const nlohmann::json& j, const std::string& where = "spec");

/// Simulates every experiment under spec.model with the "lab" seeds, averages the samples,
/// resamples on the strain grid (and each cycle on its own grid of cycle_strain_step from the
/// simulated reversal), adds the measurement noise, records the initial packing fraction if
/// asked. The description records the
/// model, the seeds and the noise (so the truth is documented with the data). A failed lab
/// run throws InputError naming the experiment (a synthetic dataset with a hole is useless).
[[nodiscard]] Dataset synthesize_dataset(ExperimentSimulator& simulator, const SyntheticSpec& spec);

}  // namespace granevo::calibration
