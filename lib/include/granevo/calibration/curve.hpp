#pragma once
/// Stress-strain curves of a drained triaxial test, and the band of K simulated replicates
/// (seeds) resampled onto the measured strains.
///   auto band = make_band(replicate_curves, measured.axial_strain);
///   band.stress_mean_Pa[i] +- band.stress_sd_Pa[i]   // at band.axial_strain[i]
/// Conventions: engineering axial strain, compression positive; total axial stress in Pa
/// (the deviator is q = sigma_a - sigma_c); volumetric strain compaction positive.
/// A curve is the loading envelope (strain strictly increasing: every point where the strain
/// exceeds all earlier strains) plus its unload-reload cycles, each hung on a reversal point
/// of the envelope (docs/calibration.md, section 1).
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

namespace granevo::calibration {

/// One branch of an unload-reload cycle, points in time order: strain strictly decreasing on
/// the unloading branch, strictly increasing on the reloading branch.
struct CurveBranch {
  std::vector<double> axial_strain;
  std::vector<double> axial_stress_Pa;
  std::vector<double> volumetric_strain;  ///< empty, or one value per strain
  [[nodiscard]] std::size_t size() const { return axial_strain.size(); }
  [[nodiscard]] bool empty() const { return axial_strain.empty(); }
  [[nodiscard]] bool has_volumetric_strain() const { return !volumetric_strain.empty(); }
};

/// An unload-reload cycle. At the reversal point (a point of the loading envelope) the platen
/// backs off: `unloading` holds the points after the reversal, strain decreasing to the
/// cycle's lowest strain; `reloading` the points on the way back up to (at most) the reversal
/// strain; loading then continues on the envelope. `reloading` is empty when the test ended
/// before the platen came back.
struct UnloadReloadCycle {
  double reversal_strain = 0.0;
  double reversal_stress_Pa = 0.0;
  CurveBranch unloading;
  CurveBranch reloading;
  /// The unloading's last strain (the reversal strain when there is no unloading point).
  [[nodiscard]] double lowest_strain() const;
  /// reversal_strain - lowest_strain().
  [[nodiscard]] double amplitude() const { return reversal_strain - lowest_strain(); }
};

struct Curve {
  /// The loading envelope: strictly increasing strain.
  std::vector<double> axial_strain;
  std::vector<double> axial_stress_Pa;
  /// Empty when not measured / not simulated; otherwise one value per strain.
  std::vector<double> volumetric_strain;
  /// Unload-reload cycles in time order (empty for a monotonic test).
  std::vector<UnloadReloadCycle> cycles;
  /// Simulated curves: the packing's solid fraction at the start of the compression (solid
  /// volume / sample volume, docs/calibration.md section 1). A measured value, with its
  /// uncertainty, is Experiment::initial_density instead.
  std::optional<double> initial_packing_fraction;

  [[nodiscard]] std::size_t size() const { return axial_strain.size(); }
  [[nodiscard]] bool has_volumetric_strain() const { return !volumetric_strain.empty(); }
};

/// Checks sizes agree, every value is finite and the strain increases strictly; then every
/// cycle: its reversal strain inside the envelope's range, unloading strictly decreasing and
/// below the reversal, reloading strictly increasing from above the unloading's lowest strain
/// up to at most the reversal strain, cycles in increasing reversal order. Throws InputError
/// naming `where` and the first bad index.
void validate_curve(const Curve& curve, const std::string& where);

/// The points of one cycle in time order, reversal point first (deviator stress q = sigma_a -
/// sigma_c): what the unload-reload modulus is computed from.
struct CyclePoints {
  std::vector<double> axial_strain;
  std::vector<double> deviator_Pa;
};
[[nodiscard]] CyclePoints cycle_points(const UnloadReloadCycle& cycle, double confining_pressure_Pa);

/// Another cycle's points at a cycle's points: for every point of cycle_points(reference,
/// sigma_c) the deviator of `other` at the same strain on the same branch (the reversal and
/// the unloading points along other's reversal + unloading, the reloading points along the
/// bottom of other's unloading + its reloading), linearly interpolated, never extrapolated. `kept` receives the index (into
/// cycle_points(reference)) of every point matched. Used to read a simulated cycle at the
/// measured strains, so both sides' unload-reload moduli come from the same strains.
[[nodiscard]] CyclePoints match_cycle_points(const UnloadReloadCycle& other, const UnloadReloadCycle& reference,
                                             double confining_pressure_Pa, std::vector<std::size_t>* kept = nullptr);

/// Linear interpolation of y(x) at `at` for strictly increasing x; nullopt outside
/// [x.front(), x.back()] (no extrapolation) or for empty input.
[[nodiscard]] std::optional<double> interpolate(const std::vector<double>& x, const std::vector<double>& y, double at);

/// The curve resampled at the given strains, keeping only those inside the curve's range
/// (cycles and initial packing fraction are copied unchanged). `kept`, if given, receives the
/// index into `strains` of every point kept.
[[nodiscard]] Curve resample(const Curve& curve, const std::vector<double>& strains,
                             std::vector<std::size_t>* kept = nullptr);

/// sigma_a - sigma_c for every point.
[[nodiscard]] std::vector<double> deviator_stress(const Curve& curve, double confining_pressure_Pa);

/// K replicate curves resampled onto a common strain grid (the measured strains) inside the
/// range every replicate covers, with the mean and the seed-to-seed standard deviation
/// (divisor K - 1; 0 when K = 1) at each point. Points of the grid outside that common range
/// are not in the band; grid_index says which grid point each band point is.
struct SimulatedBand {
  std::vector<double> axial_strain;
  std::vector<std::size_t> grid_index;
  std::vector<double> stress_mean_Pa;
  std::vector<double> stress_sd_Pa;
  /// Filled only when every replicate has volumetric strain.
  std::vector<double> volumetric_mean;
  std::vector<double> volumetric_sd;
  /// The replicates resampled onto axial_strain, for per-replicate statistics (modulus, peak),
  /// each with its own cycles and initial packing fraction.
  std::vector<Curve> replicates;

  [[nodiscard]] int n_replicates() const { return static_cast<int>(replicates.size()); }
  [[nodiscard]] std::size_t size() const { return axial_strain.size(); }
  [[nodiscard]] bool has_volumetric_strain() const { return !volumetric_mean.empty(); }
  /// Standard error of the mean stress at point i: sd / sqrt(K).
  [[nodiscard]] double stress_se_Pa(std::size_t i) const;
  [[nodiscard]] Curve mean_curve() const;
};

/// Builds the band. Throws InputError when there is no replicate, a replicate is invalid
/// (validate_curve) or the grid is not strictly increasing. An empty band (no grid point in
/// the common range) is returned as such.
[[nodiscard]] SimulatedBand make_band(const std::vector<Curve>& replicates, const std::vector<double>& strain_grid);

}  // namespace granevo::calibration
