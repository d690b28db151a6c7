#pragma once
/// Measurement datasets: a folder with manifest.json and one CSV per experiment (a drained
/// triaxial test on a packing of one particle shape). Loading validates everything and
/// reports every problem at once; writing produces a folder load_dataset reads back exactly.
///   Dataset data = load_dataset("examples/datasets/trimers");  // throws DatasetError
///   write_dataset("out/synthetic", data);
/// The format is documented in docs/calibration.md.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "granevo/calibration/curve.hpp"
#include "granevo/error.hpp"
#include "granevo/geometry/cluster.hpp"

namespace granevo::calibration {

/// The measured initial state of a sample: its packing fraction phi (solid volume of the
/// grains / sample volume at the start of shear, docs/calibration.md section 1), given either
/// as phi or as the void ratio e = 1/phi - 1, each with its one-sigma uncertainty. Kept in the
/// form given so that write_dataset writes it back unchanged.
struct InitialDensity {
  enum class Form { PackingFraction, VoidRatio };
  Form form = Form::PackingFraction;
  double value = 0.0;        ///< phi or e, as given
  double uncertainty = 0.0;  ///< one sigma, in the same form
  [[nodiscard]] static InitialDensity from_packing_fraction(double phi, double uncertainty);
  [[nodiscard]] static InitialDensity from_void_ratio(double e, double uncertainty);
  [[nodiscard]] double packing_fraction() const;              ///< phi = 1 / (1 + e)
  [[nodiscard]] double packing_fraction_uncertainty() const;  ///< sigma_phi = sigma_e / (1 + e)^2
  [[nodiscard]] double void_ratio() const;                    ///< e = 1 / phi - 1
  friend bool operator==(const InitialDensity&, const InitialDensity&) = default;
};

struct Experiment {
  std::string id;  ///< unique in the dataset; letters, digits, '_', '-', '.'
  /// The particle, lengths in metres. Built from `angles` when the manifest gave those.
  geometry::Cluster shape;
  /// Blueprint angles when the manifest gave the shape as "angles" (kept for writing back).
  std::optional<std::vector<double>> angles;
  double confining_pressure_Pa = 0.0;
  int n_particles = 0;
  double strain_rate_per_s = 0.0;
  std::string file;  ///< CSV file name, relative to the dataset folder
  /// One-sigma measurement error of a single stress / volumetric-strain reading, independent
  /// between rows (0 = not given).
  double stress_uncertainty_Pa = 0.0;
  double volumetric_strain_uncertainty = 0.0;
  /// The measured packing fraction at the start of shear, if the manifest gives it.
  std::optional<InitialDensity> initial_density;
  std::string notes;
  /// The loading envelope and, from a `segment` column, its unload-reload cycles.
  Curve curve;
};

struct Dataset {
  std::string name;
  std::string description;
  std::vector<Experiment> experiments;
  std::filesystem::path folder;  ///< where it was loaded from (empty for one built in memory)

  [[nodiscard]] const Experiment& experiment(const std::string& id) const;  ///< throws InputError
};

/// Every problem found while loading a dataset. what() is a header line followed by one
/// problem per line, each "PATH:ROW:COLUMN: message" for a CSV cell (row = line number in
/// the file, header = 1; column 1-based) or "PATH: key.path: message" for the manifest.
class DatasetError : public InputError {
public:
  DatasetError(const std::filesystem::path& folder, std::vector<std::string> problems);
  [[nodiscard]] const std::vector<std::string>& problems() const { return problems_; }

private:
  std::vector<std::string> problems_;
};

/// Limits beyond which a value is taken for a unit or sign mistake (documented in
/// docs/calibration.md).
struct DatasetLimits {
  double max_strain = 1.0;                 ///< |strain| >= 1 is absurd (engineering strain)
  double max_stress_Pa = 1e9;              ///< a granular packing at >= 1 GPa: wrong unit
  double min_stress_over_confining = 0.5;  ///< total axial stress < 0.5 sigma_c: a deviator, or wrong unit
  double max_sphere_radius_m = 1.0;
  int min_rows = 3;
  /// Plausible packing fractions of granular samples (random close packing of spheres is
  /// 0.64; long rods pack below 0.4): outside, a percentage or the porosity was given.
  double min_packing_fraction = 0.2;
  double max_packing_fraction = 0.9;
  double max_packing_fraction_uncertainty = 0.1;
  /// Rows an unloading segment needs (with the reversal point: a slope).
  int min_unloading_rows = 2;
};

/// Loads and validates a dataset folder. Throws DatasetError listing every problem:
/// manifest syntax, missing / unknown / mistyped keys, units other than "SI", bad values,
/// duplicate ids or files, shapes whose spheres overlap or do not touch, missing files,
/// CSV files in the folder that no experiment names; in each CSV: missing, unknown or
/// duplicate columns, ragged rows, non-numeric or non-finite cells, strain not strictly
/// increasing, negative or absurd values.
[[nodiscard]] Dataset load_dataset(const std::filesystem::path& folder, const DatasetLimits& limits = {});

/// Parses one experiment CSV; problems are appended to `problems` (prefixed with
/// `display_path`), and the returned curve holds the rows that parsed.
[[nodiscard]] Curve parse_curve_csv(const std::string& text, const std::string& display_path,
                                    double confining_pressure_Pa, std::vector<std::string>& problems,
                                    const DatasetLimits& limits = {});

/// The manifest of a dataset (without reading or writing CSVs).
[[nodiscard]] nlohmann::json manifest_json(const Dataset& dataset);
/// Writes a curve as CSV (shortest round-trip digits, so it reads back bit-identical); with
/// cycles, rows in time order with a `segment` column. Throws InputError when a cycle's
/// reversal strain is not a point of the envelope.
void write_curve_csv(const Curve& curve, std::ostream& out);
/// Writes manifest.json and every experiment's CSV into `folder` (created; files written
/// atomically). Throws InputError if the dataset would not load back (duplicate ids, ...).
void write_dataset(const std::filesystem::path& folder, const Dataset& dataset);

}  // namespace granevo::calibration
