#pragma once
/// The triaxial test protocol: every physical and numerical setting of granevo's DEM fitness,
/// with the paper's values as defaults (docs/triaxial.md justifies each one). Plain data;
/// validate() names the first bad setting by its JSON key path.
///   TriaxialProtocol p;                       // the defaults
///   p.loading.confining_pressure_Pa = 40e3;   // a softer confinement
///   p.validate();
///   auto q = TriaxialProtocol::from_json(p.to_json());
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace granevo::dem {

/// One size class of a polydisperse packing: the cluster scaled by `scale` (sphere radii and
/// centre spacing), making up `mass_fraction` of the solid mass.
struct SizeClass {
  double scale = 1.0;
  double mass_fraction = 1.0;
};

struct ParticleSettings {
  int count = 300;                       ///< clumps in the packing
  double sphere_radius_m = 2.5e-3;       ///< radius of each sphere of a clump (5 mm beads)
  double density_kg_per_m3 = 1200.0;     ///< the 3-D printed polymer of the paper
  std::vector<SizeClass> size_distribution{SizeClass{}};
};

/// A `fix property/global` entry the deck defines. Either one value per contact pair class
/// (grain-grain, grain-lateral wall, grain-platen) rendered as the 3x3 `peratomtypepair`
/// matrix, or `raw` text after the property name (e.g. "scalar 2.0").
struct PropertyValue {
  double grain = 0.0;
  double lateral_wall = 0.0;
  double platen = 0.0;
  std::string raw;
  [[nodiscard]] static PropertyValue all(double v) { return {v, v, v, {}}; }
};

/// Contact law. The paper's: linear normal spring k_n = 2 pi sigma_y R, tangential spring
/// k_t = k_n / 5, Coulomb friction 0.25; absolute (mass-independent) viscous damping.
struct ContactSettings {
  double yield_stress_Pa = 70e6;                   ///< sigma_y in k_n = 2 pi sigma_y R
  std::optional<double> normal_stiffness_N_per_m;  ///< overrides the yield-stress rule
  double tangential_stiffness_ratio = 0.2;         ///< k_t / k_n
  double friction = 0.25;                          ///< grain-grain Coulomb coefficient
  /// Normal and tangential damping as a fraction of the critical damping 2 sqrt(k_n m / 2) of
  /// two single spheres of mass m.
  double damping_ratio = 0.3;
  /// The LIGGGHTS model chain: `model <normal_model> tangential <tangential_model>
  /// [cohesion <cohesion_model>] [rolling_friction <rolling_model>] <model_keywords>`.
  std::string normal_model = "hooke/stiffness";
  std::string tangential_model = "history";
  std::string cohesion_model;
  std::string rolling_model;
  std::string model_keywords = "absolute_damping on";
  /// Extra or overriding `fix property/global` entries, by property name (kn, kt,
  /// gamman_abs, gammat_abs and coefficientFriction are derived from the settings above
  /// unless named here).
  std::map<std::string, PropertyValue> properties;
};

/// The sample's boundary: a ring of flat servo plates (frictionless: the latex membrane) and
/// rigid platens with grain friction.
struct WallSettings {
  int lateral_plates = 12;
  double lateral_friction = 0.0;
  double platen_friction = 0.25;
  double stiffness_factor = 1.0;   ///< wall k_n and k_t = factor x grain values
  double damping_factor = 0.5;     ///< wall damping = factor x grain damping
};

/// Packing generation: clumps inserted at reduced radius in a dilute cell, grown to full size
/// (radius expansion), then the walls close in until the confining stress is reached.
struct PackingSettings {
  double aspect_ratio = 2.0;                ///< H / D of the consolidated sample
  double initial_radius_fraction = 0.7;     ///< sphere radius at insertion / final radius
  double insertion_packing_fraction = 0.3;  ///< full-size solid fraction of the insertion cell
  double assumed_packing_fraction = 0.58;   ///< used only to size the cell for H / D
  int growth_steps = 3000;
  double compaction_strain_rate_per_s = 20.0;  ///< isotropic closing rate of the walls (below 30 % of the target stress)
  /// Grain friction while packing (unset: contact.friction). Low friction while packing
  /// mimics the tapping that densifies the experiment's samples.
  std::optional<double> friction = 0.1;
  /// Background viscous damping of every sphere while packing (fix viscous, gamma = m /
  /// damping_time_s), removed before the compression; 0 switches it off.
  double damping_time_s = 0.0;
  double max_overlap_ratio = 0.05;          ///< reject a packing with a grain overlap above this x R
  int max_attempts = 3;                     ///< packings tried (new derived seed each) before failing
};

/// The walls. While packing they close in together at one strain rate (isotropic compaction,
/// slowing down as the mean stress approaches the target) until the mean stress reaches
/// `handover_fraction` of the confining stress; from then on each wall is servo-controlled:
/// wall velocity = G (F_target - F) with the admittance G chosen as `stability_fraction` of
/// the explicit stability limit of its contacts (pressure independent).
struct ServoSettings {
  double stability_fraction = 0.5;   ///< 0.25 lagged twice as much (2.6 % vs 1.3 % lateral error)
  double handover_fraction = 0.9;
  int update_steps = 200;                  ///< targets (stress x current area) refreshed every this many steps
};

/// Isotropic consolidation: done once every wall stress is within `stress_tolerance` of the
/// confining stress and the grains' rms speed is below `speed_tolerance_m_per_s`, for
/// `hold_checks` consecutive servo updates.
struct ConsolidationSettings {
  double stress_tolerance = 0.01;
  double speed_tolerance_m_per_s = 1e-2;
  int hold_checks = 3;
  double max_time_s = 0.2;   ///< simulated time allowed before the consolidation is reported unreachable
};

/// One unloading-reloading cycle: at axial strain `at_strain` (on the loading path) the platen
/// reverses, unloads by `amplitude` of strain and reloads back to `at_strain`, where loading
/// goes on.
struct UnloadReloadCycle {
  double at_strain = 0.003;
  double amplitude = 0.0005;
};

/// Unloading-reloading cycles during compression (the elastic modulus of the contact
/// network). `enabled` switches them on; the cycles are `cycles` (in increasing at_strain)
/// or, when that list is empty, the single cycle `at_strain` / `amplitude` (the original
/// one-cycle keys, still read and written).
struct UnloadReloadSettings {
  bool enabled = false;
  double at_strain = 0.003;
  double amplitude = 0.0005;
  std::vector<UnloadReloadCycle> cycles;
  /// The cycles the test performs, in order: none unless enabled.
  [[nodiscard]] std::vector<UnloadReloadCycle> schedule() const;
};

/// How the platen speed follows from loading.strain_rate_per_s.
enum class RateRule {
  /// v = strain_rate_per_s x reference_height_m: one platen speed for every sample size. It
  /// changes the small-strain modulus by at most 1.2 % against strain-rate at 150-2000
  /// clumps; the modulus's drift with size (58 -> 48 MPa) is a size effect under either rule
  /// (docs/triaxial.md, "The rate rule and the modulus against sample size").
  PlatenSpeed,
  /// v = strain_rate_per_s x H0 (the sample's own height): the original rule.
  StrainRate,
};
[[nodiscard]] std::string to_string(RateRule r);
[[nodiscard]] RateRule parse_rate_rule(const std::string& name, const std::string& where = "rate_rule");

/// Strain-controlled axial compression under constant lateral stress.
struct LoadingSettings {
  double confining_pressure_Pa = 85e3;
  /// The strain rate of a sample of height reference_height_m (rate_rule platen-speed), or of
  /// every sample (strain-rate). 1 /s at 0.08 m (about the default 300-trimer sample): 0.08 m/s.
  double strain_rate_per_s = 1.0;
  RateRule rate_rule = RateRule::PlatenSpeed;
  double reference_height_m = 0.08;
  /// Beyond fast_after_strain the platen moves fast_rate_factor times faster (after a ramp;
  /// unload-reload cycles still run at the base speed). 1: one speed for the whole test.
  double fast_rate_factor = 1.0;
  double fast_after_strain = 0.003;
  double final_strain = 0.04;
  double ramp_strain = 2.5e-4;    ///< the platen speed ramps up linearly over this much strain
  double sample_strain = 2.5e-5;  ///< stress-strain sample spacing (each sample is a time average)
  UnloadReloadSettings unload_reload;
  /// "shear" (the whole test) or "packing": stop after consolidation and the packing checks,
  /// returning the consolidated state (packing fraction, confining stress, ...) with status
  /// ok and no curve; costs only insert + grow + consolidate.
  std::string stop_after = "shear";
  [[nodiscard]] bool packing_only() const { return stop_after == "packing"; }
};

enum class ModulusEstimator {
  SmallStrainSlope,  ///< least-squares slope of axial stress over [0, small_strain_window]
  InitialSlope,  ///< least-squares slope of axial stress over [0, window]
  Secant,        ///< (sigma(window) - sigma(0)) / window
  Hyperbolic,    ///< initial tangent 1/a of q = eps / (a + b eps) fitted over [0, hyperbolic_max_strain]
  UnloadReload,  ///< least-squares slope of the first cycle's unloading branch
};

[[nodiscard]] std::string to_string(ModulusEstimator e);
/// "small-strain-slope", "initial-slope", "secant", "hyperbolic", "unload-reload"; throws
/// InputError naming `where`.
[[nodiscard]] ModulusEstimator parse_modulus_estimator(const std::string& name, const std::string& where = "estimator");

/// The default fitness is the small-strain slope over 0-0.1 %: docs/triaxial.md shows it is
/// 2-4x less noisy per core-second than the 0-0.25 % slope and separates rods from compact
/// trimers at every packing size tried.
struct AnalysisSettings {
  ModulusEstimator estimator = ModulusEstimator::SmallStrainSlope;
  double small_strain_window = 0.001;      ///< window of the small-strain slope: 0-0.1 %
  double window_strain = 0.0025;           ///< window of the initial slope: 0-0.25 %
  double hyperbolic_max_strain = 0.02;
  std::vector<double> secant_strains{0.0025, 0.005};
};

struct NumericsSettings {
  /// Time step; if unset, timestep_fraction x sqrt(m_sphere / k_n).
  std::optional<double> timestep_s;
  double timestep_fraction = 0.18;
  double neighbor_skin_fraction = 0.4;   ///< neighbour skin / sphere radius
  /// LIGGGHTS' neigh_modify one (page = 10 x one). LIGGGHTS' default 2000 (page 100000) made
  /// every mesh wall clear a 100 kB page every step: 13 % of a run's time (docs/triaxial.md).
  int neighbor_max_per_atom = 200;
};

/// Extra deck text inserted at a named hook of the template: setup, after_packing,
/// before_shear, finish.
struct DeckFragment {
  std::string hook;
  std::string text;
};

struct DeckSettings {
  std::string template_path;                ///< empty: the built-in liggghts_templates/triaxial.in.template
  std::vector<DeckFragment> fragments;
};

struct TriaxialProtocol {
  ParticleSettings particles;
  ContactSettings contact;
  WallSettings walls;
  PackingSettings packing;
  ServoSettings servo;
  ConsolidationSettings consolidation;
  LoadingSettings loading;
  AnalysisSettings analysis;
  NumericsSettings numerics;
  DeckSettings deck;

  /// The protocol for fitness evaluations (campaigns): the defaults, compressed only to
  /// 0.3 % strain, which every small-strain estimator needs and costs a fraction of the 4 %
  /// test (docs/triaxial.md, "precision per cost").
  [[nodiscard]] static TriaxialProtocol fitness();

  /// Throws InputError naming the key path under `where` ("protocol.loading.final_strain:
  /// must be > 0, got -1").
  void validate(const std::string& where = "protocol") const;

  [[nodiscard]] nlohmann::json to_json() const;
  /// Reads a (possibly partial) protocol over the defaults; unknown keys and wrong types are
  /// errors naming their key path, and the result is validated.
  [[nodiscard]] static TriaxialProtocol from_json(const nlohmann::json& j, const std::string& where = "protocol");

  // Derived quantities.
  [[nodiscard]] double normal_stiffness_N_per_m() const;
  [[nodiscard]] double tangential_stiffness_N_per_m() const;
  [[nodiscard]] double sphere_mass_kg() const;
  [[nodiscard]] double damping_Ns_per_m() const;
  [[nodiscard]] double timestep() const;
  /// The base platen speed for a sample of height H0 (m/s), by loading.rate_rule.
  [[nodiscard]] double platen_speed_m_per_s(double sample_height_m) const;
  /// I = strain_rate d sqrt(rho / p) with d the sphere diameter and strain_rate the base
  /// platen speed / H0 (H0 = reference_height_m if not given).
  [[nodiscard]] double inertial_number(double sample_height_m = 0.0) const;
};

/// The hooks a DeckFragment may name.
[[nodiscard]] const std::vector<std::string>& deck_hooks();

}  // namespace granevo::dem
