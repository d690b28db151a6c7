#include "granevo/calibration/dataset.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include "granevo/geometry/blueprint.hpp"
#include "granevo/io/files.hpp"
#include "text.hpp"

namespace granevo::calibration {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

const std::vector<std::string> kDatasetKeys = {"name", "units", "description", "experiments"};
const std::vector<std::string> kExperimentKeys = {"id",
                                                  "shape",
                                                  "confining_pressure_Pa",
                                                  "n_particles",
                                                  "strain_rate_per_s",
                                                  "file",
                                                  "stress_uncertainty_Pa",
                                                  "volumetric_strain_uncertainty",
                                                  "initial_packing_fraction",
                                                  "initial_packing_fraction_uncertainty",
                                                  "initial_void_ratio",
                                                  "initial_void_ratio_uncertainty",
                                                  "notes"};
const std::vector<std::string> kShapeKeys = {"sphere_radius_m", "centers_m", "angles"};
const std::vector<std::string> kColumns = {"axial_strain", "axial_stress_Pa", "volumetric_strain", "segment"};
constexpr double kUserContactTolerance = 1e-6;

using detail::join;

std::string shortest(double v) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, v);
  return std::string(buffer, result.ptr);
}

std::string trim(const std::string& s) {
  const auto first = s.find_first_not_of(" \t\r");
  if (first == std::string::npos) return "";
  const auto last = s.find_last_not_of(" \t\r");
  return s.substr(first, last - first + 1);
}

std::vector<std::string> split_commas(const std::string& line) {
  std::vector<std::string> cells;
  std::string cell;
  std::stringstream stream(line);
  while (std::getline(stream, cell, ',')) cells.push_back(trim(cell));
  if (!line.empty() && line.back() == ',') cells.emplace_back();
  return cells;
}

// Collects "PATH: key.path: message, got VALUE" problems for one manifest.
class ManifestChecker {
public:
  ManifestChecker(std::string display, std::vector<std::string>& problems, const DatasetLimits& limits)
      : display_(std::move(display)), problems_(problems), limits_(limits) {}

  void problem(const std::string& key, const std::string& message, const json* value = nullptr) {
    problems_.push_back(display_ + ": " + key + ": " + message + (value ? ", got " + value->dump() : ""));
  }

  void check_keys(const json& object, const std::string& where, const std::vector<std::string>& known) {
    for (const auto& [key, value] : object.items())
      if (std::find(known.begin(), known.end(), key) == known.end())
        problem(prefix(where) + key, "unknown key (known: " + join(known) + ")", &value);
  }

  const json* require(const json& object, const std::string& where, const std::string& key) {
    if (!object.contains(key)) {
      problem(prefix(where) + key, "missing");
      return nullptr;
    }
    return &object.at(key);
  }

  std::optional<double> number(const json& object, const std::string& where, const std::string& key, bool required) {
    if (!object.contains(key)) {
      if (required) problem(prefix(where) + key, "missing");
      return std::nullopt;
    }
    const json& v = object.at(key);
    if (!v.is_number()) {
      problem(prefix(where) + key, "must be a number", &v);
      return std::nullopt;
    }
    const double d = v.get<double>();
    if (!std::isfinite(d)) {
      problem(prefix(where) + key, "must be finite", &v);
      return std::nullopt;
    }
    return d;
  }

  std::optional<std::string> string(const json& object, const std::string& where, const std::string& key,
                                    bool required) {
    if (!object.contains(key)) {
      if (required) problem(prefix(where) + key, "missing");
      return std::nullopt;
    }
    const json& v = object.at(key);
    if (!v.is_string()) {
      problem(prefix(where) + key, "must be a string", &v);
      return std::nullopt;
    }
    return v.get<std::string>();
  }

  const DatasetLimits& limits() const { return limits_; }

private:
  static std::string prefix(const std::string& where) { return where.empty() ? "" : where + "."; }
  std::string display_;
  std::vector<std::string>& problems_;
  const DatasetLimits& limits_;
};

bool valid_id(const std::string& id) {
  return !id.empty() && std::all_of(id.begin(), id.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.';
  });
}

std::optional<geometry::Cluster> parse_shape(ManifestChecker& check, const json& shape, const std::string& where,
                                             std::optional<std::vector<double>>& angles_out) {
  if (!shape.is_object()) {
    check.problem(where, "must be an object with sphere_radius_m and centers_m or angles", &shape);
    return std::nullopt;
  }
  check.check_keys(shape, where, kShapeKeys);
  double radius = 0.0;
  bool radius_ok = false;
  if (const auto r = check.number(shape, where, "sphere_radius_m", true)) {
    radius_ok = *r > 0.0 && *r < check.limits().max_sphere_radius_m;
    if (radius_ok) radius = *r;
    else
      check.problem(where + ".sphere_radius_m",
                    "must be > 0 and < " + shortest(check.limits().max_sphere_radius_m) + " (metres)",
                    &shape.at("sphere_radius_m"));
  }
  const bool has_centers = shape.contains("centers_m"), has_angles = shape.contains("angles");
  if (has_centers == has_angles) {
    check.problem(where, has_centers ? "give either centers_m or angles, not both" : "missing centers_m or angles");
    return std::nullopt;
  }
  if (has_angles) {
    const json& a = shape.at("angles");
    std::vector<double> angles;
    bool ok = a.is_array();
    if (!ok) check.problem(where + ".angles", "must be an array of numbers (radians)", &a);
    for (std::size_t i = 0; ok && i < a.size(); ++i) {
      if (!a[i].is_number() || !std::isfinite(a[i].get<double>())) {
        check.problem(where + ".angles[" + std::to_string(i) + "]", "must be a finite number (radians)", &a[i]);
        ok = false;
      } else {
        angles.push_back(a[i].get<double>());
      }
    }
    if (ok && angles.size() % 2 != 0) {
      check.problem(where + ".angles", "must hold an even number of angles (theta, phi per sphere after the first)", &a);
      ok = false;
    }
    if (!ok || !radius_ok) return std::nullopt;
    angles_out = angles;
    return geometry::build_cluster(geometry::Blueprint::from_angles(angles), radius);
  }
  const json& c = shape.at("centers_m");
  if (!c.is_array() || c.empty()) {
    check.problem(where + ".centers_m", "must be a non-empty array of [x, y, z] (metres)", &c);
    return std::nullopt;
  }
  geometry::Cluster cluster;
  bool ok = true;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const json& p = c[i];
    const bool good = p.is_array() && p.size() == 3 && std::all_of(p.begin(), p.end(), [](const json& v) {
      return v.is_number() && std::isfinite(v.get<double>());
    });
    if (!good) {
      check.problem(where + ".centers_m[" + std::to_string(i) + "]", "must be [x, y, z], finite numbers (metres)", &p);
      ok = false;
      continue;
    }
    cluster.centers.emplace_back(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
  }
  if (!ok || !radius_ok) return std::nullopt;
  cluster.sphere_radius = radius;
  try {
    geometry::validate_cluster(cluster, kUserContactTolerance);
  } catch (const InputError& e) {
    check.problem(where + ".centers_m", std::string("not a valid particle: ") + e.what());
    return std::nullopt;
  }
  return cluster;
}

// initial_packing_fraction / initial_void_ratio with its uncertainty (one of the two forms).
std::optional<InitialDensity> parse_initial_density(ManifestChecker& check, const json& e, const std::string& where) {
  const DatasetLimits& limits = check.limits();
  const bool has_phi = e.contains("initial_packing_fraction"), has_e = e.contains("initial_void_ratio");
  for (const std::string form : {"initial_packing_fraction", "initial_void_ratio"})
    if (e.contains(form + "_uncertainty") && !e.contains(form))
      check.problem(where + "." + form + "_uncertainty", "given without " + form, &e.at(form + "_uncertainty"));
  if (has_phi && has_e) {
    check.problem(where, "give initial_packing_fraction or initial_void_ratio (e = 1/phi - 1), not both");
    return std::nullopt;
  }
  if (!has_phi && !has_e) return std::nullopt;
  const std::string key = has_phi ? "initial_packing_fraction" : "initial_void_ratio";
  const auto value = check.number(e, where, key, true);
  const auto sd = [&]() -> std::optional<double> {
    if (!e.contains(key + "_uncertainty")) {
      check.problem(where + "." + key + "_uncertainty",
                    "missing: the one-sigma uncertainty of the measured " + std::string(has_phi ? "packing fraction" : "void ratio") +
                        " (e.g. from the mass and volume measurements)");
      return std::nullopt;
    }
    return check.number(e, where, key + "_uncertainty", true);
  }();
  bool ok = value && sd;
  const double phi_lo = limits.min_packing_fraction, phi_hi = limits.max_packing_fraction;
  if (value && has_phi && !(*value >= phi_lo && *value <= phi_hi)) {
    check.problem(where + "." + key,
                  "must be in [" + shortest(phi_lo) + ", " + shortest(phi_hi) +
                      "] (solid volume / sample volume, a fraction: not a percentage, not the porosity 1 - phi)",
                  &e.at(key));
    ok = false;
  }
  const double e_lo = 1.0 / phi_hi - 1.0, e_hi = 1.0 / phi_lo - 1.0;
  if (value && !has_phi && !(*value >= e_lo && *value <= e_hi)) {
    check.problem(where + "." + key,
                  "must be in [" + shortest(e_lo) + ", " + shortest(e_hi) + "] (void volume / solid volume; packing fraction " +
                      shortest(phi_lo) + "-" + shortest(phi_hi) + ")",
                  &e.at(key));
    ok = false;
  }
  if (sd) {
    // The uncertainty as a packing fraction (sigma_phi = sigma_e / (1 + e)^2).
    const double scale = has_phi || !value ? 1.0 : 1.0 / ((1.0 + *value) * (1.0 + *value));
    const double max_sd = limits.max_packing_fraction_uncertainty;
    if (!(*sd >= 0.0 && *sd * scale < max_sd)) {
      check.problem(where + "." + key + "_uncertainty",
                    "must be >= 0 (one sigma) and " +
                        std::string(has_phi ? "< " + shortest(max_sd)
                                            : "below " + shortest(max_sd) + " as a packing fraction (sigma_e / (1 + e)^2)"),
                    &e.at(key + "_uncertainty"));
      ok = false;
    }
  }
  if (!ok) return std::nullopt;
  return has_phi ? InitialDensity::from_packing_fraction(*value, *sd) : InitialDensity::from_void_ratio(*value, *sd);
}

struct ParsedManifest {
  Dataset dataset;
  std::vector<bool> file_ok;  // the experiment names a usable file
};

ParsedManifest parse_manifest(const json& manifest, const std::string& display, std::vector<std::string>& problems,
                              const DatasetLimits& limits) {
  ManifestChecker check(display, problems, limits);
  ParsedManifest out;
  if (!manifest.is_object()) {
    check.problem("(top level)", "must be an object with name, units and experiments");
    return out;
  }
  check.check_keys(manifest, "", kDatasetKeys);
  if (auto name = check.string(manifest, "", "name", true)) {
    if (trim(*name).empty()) check.problem("name", "must not be empty", &manifest.at("name"));
    out.dataset.name = *name;
  }
  if (auto units = check.string(manifest, "", "units", true); units && *units != "SI")
    check.problem("units", "must be \"SI\" (metres, pascals, seconds)", &manifest.at("units"));
  if (auto description = check.string(manifest, "", "description", false)) out.dataset.description = *description;

  const json* experiments = check.require(manifest, "", "experiments");
  if (!experiments) return out;
  if (!experiments->is_array() || experiments->empty()) {
    check.problem("experiments", "must be a non-empty array", experiments);
    return out;
  }
  std::map<std::string, std::size_t> ids, files;
  for (std::size_t i = 0; i < experiments->size(); ++i) {
    const std::string where = "experiments[" + std::to_string(i) + "]";
    const json& e = (*experiments)[i];
    Experiment x;
    bool file_ok = false;
    if (!e.is_object()) {
      check.problem(where, "must be an object", &e);
      out.dataset.experiments.push_back(x);
      out.file_ok.push_back(false);
      continue;
    }
    check.check_keys(e, where, kExperimentKeys);
    if (auto id = check.string(e, where, "id", true)) {
      if (!valid_id(*id)) {
        check.problem(where + ".id", "must be non-empty letters, digits, '_', '-' or '.'", &e.at("id"));
      } else if (auto [it, inserted] = ids.emplace(*id, i); !inserted) {
        check.problem(where + ".id", "duplicate of experiments[" + std::to_string(it->second) + "].id", &e.at("id"));
      }
      x.id = *id;
    }
    if (const json* shape = check.require(e, where, "shape")) {
      if (auto cluster = parse_shape(check, *shape, where + ".shape", x.angles)) x.shape = *cluster;
    }
    if (auto p = check.number(e, where, "confining_pressure_Pa", true)) {
      if (!(*p > 0.0 && *p < limits.max_stress_Pa)) {
        check.problem(where + ".confining_pressure_Pa", "must be > 0 and < " + shortest(limits.max_stress_Pa) + " Pa",
                      &e.at("confining_pressure_Pa"));
      } else {
        x.confining_pressure_Pa = *p;
      }
    }
    if (auto n = check.number(e, where, "n_particles", true)) {
      if (!(*n >= 1.0 && *n == std::floor(*n) && *n < 1e9)) {
        check.problem(where + ".n_particles", "must be a whole number >= 1", &e.at("n_particles"));
      } else {
        x.n_particles = static_cast<int>(*n);
      }
    }
    if (auto rate = check.number(e, where, "strain_rate_per_s", true)) {
      if (!(*rate > 0.0)) check.problem(where + ".strain_rate_per_s", "must be > 0 (1/s)", &e.at("strain_rate_per_s"));
      x.strain_rate_per_s = *rate;
    }
    if (auto file = check.string(e, where, "file", true)) {
      const fs::path p(*file);
      bool escapes = false;
      for (const auto& part : p) escapes = escapes || part == "..";
      if (trim(*file).empty() || p.is_absolute() || escapes) {
        check.problem(where + ".file", "must be a file name inside the dataset folder", &e.at("file"));
      } else if (auto [it, inserted] = files.emplace(p.lexically_normal().string(), i); !inserted) {
        check.problem(where + ".file", "already used by experiments[" + std::to_string(it->second) + "]", &e.at("file"));
      } else {
        file_ok = true;
      }
      x.file = *file;
    }
    if (auto u = check.number(e, where, "stress_uncertainty_Pa", false)) {
      if (!(*u >= 0.0)) check.problem(where + ".stress_uncertainty_Pa", "must be >= 0 (one sigma, Pa)", &e.at("stress_uncertainty_Pa"));
      x.stress_uncertainty_Pa = *u;
    }
    if (auto u = check.number(e, where, "volumetric_strain_uncertainty", false)) {
      if (!(*u >= 0.0 && *u < limits.max_strain))
        check.problem(where + ".volumetric_strain_uncertainty", "must be >= 0 and < " + shortest(limits.max_strain),
                      &e.at("volumetric_strain_uncertainty"));
      x.volumetric_strain_uncertainty = *u;
    }
    x.initial_density = parse_initial_density(check, e, where);
    if (auto notes = check.string(e, where, "notes", false)) x.notes = *notes;
    out.dataset.experiments.push_back(std::move(x));
    out.file_ok.push_back(file_ok);
  }
  return out;
}

// One accepted CSV row, in file order.
struct CsvRow {
  double strain, stress, volumetric;
  long segment;
};

// The envelope and the cycles of rows in time order: a row of a loading (even) segment whose
// strain exceeds every earlier strain is on the envelope; other loading rows are a cycle's
// reloading; unloading (odd) rows are a cycle's unloading, whose reversal is the row before it.
Curve curve_from_rows(const std::vector<CsvRow>& rows, bool volumetric) {
  Curve c;
  double max_strain = -std::numeric_limits<double>::infinity();
  long previous_segment = 0;
  const CsvRow* previous = nullptr;
  auto push = [volumetric](std::vector<double>& x, std::vector<double>& y, std::vector<double>& v, const CsvRow& r) {
    x.push_back(r.strain);
    y.push_back(r.stress);
    if (volumetric) v.push_back(r.volumetric);
  };
  for (const CsvRow& r : rows) {
    if (r.segment % 2 == 1) {
      if (r.segment != previous_segment || c.cycles.empty()) {
        UnloadReloadCycle cycle;
        cycle.reversal_strain = previous ? previous->strain : r.strain;
        cycle.reversal_stress_Pa = previous ? previous->stress : r.stress;
        c.cycles.push_back(std::move(cycle));
      }
      auto& b = c.cycles.back().unloading;
      push(b.axial_strain, b.axial_stress_Pa, b.volumetric_strain, r);
    } else if (r.strain > max_strain) {
      push(c.axial_strain, c.axial_stress_Pa, c.volumetric_strain, r);
    } else if (!c.cycles.empty()) {
      auto& b = c.cycles.back().reloading;
      push(b.axial_strain, b.axial_stress_Pa, b.volumetric_strain, r);
    }
    max_strain = std::max(max_strain, r.strain);
    previous_segment = r.segment;
    previous = &r;
  }
  return c;
}

std::string experiment_csv_text(const Curve& curve) {
  std::ostringstream out;
  write_curve_csv(curve, out);
  return out.str();
}

void check_volumetric_uncertainty(const Experiment& x, std::size_t i, const std::string& display,
                                  std::vector<std::string>& problems) {
  if (x.volumetric_strain_uncertainty > 0.0 && !x.curve.has_volumetric_strain())
    problems.push_back(display + ": experiments[" + std::to_string(i) +
                       "].volumetric_strain_uncertainty: given, but " + x.file + " has no volumetric_strain column");
}

}  // namespace

InitialDensity InitialDensity::from_packing_fraction(double phi, double uncertainty) {
  return {Form::PackingFraction, phi, uncertainty};
}

InitialDensity InitialDensity::from_void_ratio(double e, double uncertainty) { return {Form::VoidRatio, e, uncertainty}; }

double InitialDensity::packing_fraction() const { return form == Form::PackingFraction ? value : 1.0 / (1.0 + value); }

double InitialDensity::packing_fraction_uncertainty() const {
  return form == Form::PackingFraction ? uncertainty : uncertainty / ((1.0 + value) * (1.0 + value));
}

double InitialDensity::void_ratio() const { return form == Form::VoidRatio ? value : 1.0 / value - 1.0; }

const Experiment& Dataset::experiment(const std::string& id) const {
  for (const auto& e : experiments)
    if (e.id == id) return e;
  throw InputError("experiment id", "must name an experiment of dataset '" + name + "'", "'" + id + "'");
}

DatasetError::DatasetError(const fs::path& folder, std::vector<std::string> problems)
    : InputError([&] {
        std::string msg = "dataset " + folder.string() + ": " + std::to_string(problems.size()) +
                          (problems.size() == 1 ? " problem" : " problems");
        for (const auto& p : problems) msg += "\n" + p;
        return msg;
      }()),
      problems_(std::move(problems)) {}

Curve parse_curve_csv(const std::string& text, const std::string& display, double confining_pressure_Pa,
                      std::vector<std::string>& problems, const DatasetLimits& limits) {
  auto at = [&](std::size_t row, std::size_t col) {
    return display + ":" + std::to_string(row) + ":" + std::to_string(col) + ": ";
  };
  Curve curve;
  std::vector<std::string> lines;
  {
    std::stringstream stream(text);
    std::string line;
    while (std::getline(stream, line)) lines.push_back(line);
  }
  if (lines.empty() || trim(lines[0]).empty()) {
    problems.push_back(display + ":1: header: missing, expected axial_strain,axial_stress_Pa[,volumetric_strain]");
    return curve;
  }
  if (lines[0].rfind("\xEF\xBB\xBF", 0) == 0) lines[0].erase(0, 3);  // a UTF-8 byte-order mark
  const std::vector<std::string> header = split_commas(lines[0]);
  if (header.size() == 1 && lines[0].find(';') != std::string::npos)
    problems.push_back(display + ":1: header: columns must be separated by commas, not semicolons");
  std::map<std::string, std::size_t> column;  // name -> 0-based index
  bool header_ok = true;
  for (std::size_t c = 0; c < header.size(); ++c) {
    if (std::find(kColumns.begin(), kColumns.end(), header[c]) == kColumns.end()) {
      problems.push_back(at(1, c + 1) + "header: unknown column '" + header[c] + "' (known: " + join(kColumns) + ")");
      header_ok = false;
    } else if (auto [it, inserted] = column.emplace(header[c], c); !inserted) {
      problems.push_back(at(1, c + 1) + "header: duplicate column '" + header[c] + "' (first in column " +
                         std::to_string(it->second + 1) + ")");
      header_ok = false;
    }
  }
  for (const std::string required : {"axial_strain", "axial_stress_Pa"})
    if (!column.count(required)) {
      problems.push_back(display + ":1: header: missing column '" + required + "'");
      header_ok = false;
    }
  if (!header_ok) return curve;
  const std::size_t c_strain = column.at("axial_strain"), c_stress = column.at("axial_stress_Pa");
  const bool has_vol = column.count("volumetric_strain") > 0;
  const std::size_t c_vol = has_vol ? column.at("volumetric_strain") : 0;

  const bool has_segment = column.count("segment") > 0;
  const std::size_t c_segment = has_segment ? column.at("segment") : 0;

  std::size_t rows = 0;
  std::optional<std::pair<std::size_t, double>> previous_strain;  // (row, value)
  // Segments: the previous row's segment, the largest strain so far, and that largest strain
  // when the current segment began (a reloading segment must get past it).
  std::optional<long> previous_segment;
  double max_strain = -1.0, max_at_segment_start = -1.0;
  std::size_t segment_rows = 0, segment_first_row = 0;
  std::vector<CsvRow> accepted;
  auto segment_name = [](long k) {
    return k == 0 ? std::string("loading segment 0") : (k % 2 ? "unloading segment " : "reloading segment ") + std::to_string(k);
  };
  auto close_segment = [&] {
    // An unloading segment needs enough rows for a slope.
    if (previous_segment && *previous_segment % 2 == 1 && segment_rows < static_cast<std::size_t>(limits.min_unloading_rows))
      problems.push_back(at(segment_first_row, c_segment + 1) + "segment: " + segment_name(*previous_segment) + " has " +
                         std::to_string(segment_rows) + " row" + (segment_rows == 1 ? "" : "s") + ", needs at least " +
                         std::to_string(limits.min_unloading_rows) + " (the unload-reload modulus is a slope)");
  };
  for (std::size_t li = 1; li < lines.size(); ++li) {
    const std::size_t row = li + 1;
    if (trim(lines[li]).empty()) continue;
    ++rows;
    const auto cells = split_commas(lines[li]);
    bool row_ok = true;
    if (cells.size() != header.size()) {
      const std::size_t col = std::min(cells.size(), header.size()) + 1;
      problems.push_back(at(row, col) + "row has " + std::to_string(cells.size()) + " cells, the header has " +
                         std::to_string(header.size()));
      row_ok = false;
    }
    std::vector<std::optional<double>> values(header.size());
    for (std::size_t c = 0; c < header.size() && c < cells.size(); ++c) {
      const std::string& cell = cells[c];
      if (cell.empty()) {
        problems.push_back(at(row, c + 1) + header[c] + ": empty cell");
        row_ok = false;
        continue;
      }
      double v = 0.0;
      const char* begin = cell.data() + (cell.size() > 1 && cell[0] == '+' ? 1 : 0);
      const char* end = cell.data() + cell.size();
      const auto res = std::from_chars(begin, end, v);
      if (res.ec != std::errc() || res.ptr != end) {
        const bool non_finite = res.ptr == end && res.ec == std::errc::result_out_of_range;
        problems.push_back(at(row, c + 1) + header[c] + (non_finite ? ": out of range" : ": not a number") +
                           ", got '" + cell + "'");
        row_ok = false;
        continue;
      }
      if (!std::isfinite(v)) {
        problems.push_back(at(row, c + 1) + header[c] + ": must be finite, got '" + cell + "'");
        row_ok = false;
        continue;
      }
      values[c] = v;
    }
    // The segment first: it decides which way the strain must go.
    long segment = previous_segment.value_or(0);
    bool segment_known = true;  // an invalid segment cell says nothing about the strain's direction
    if (has_segment) {
      segment_known = false;
      if (auto v = values[c_segment]) {
        const std::string pre = at(row, c_segment + 1) + "segment: ";
        if (!(*v >= 0.0 && *v == std::floor(*v) && *v < 1e6)) {
          problems.push_back(pre + "must be a whole number >= 0 (0 loading, 1 unloading, 2 reloading, 3 unloading, ...), got " +
                             cells[c_segment]);
          row_ok = false;
        } else {
          const long k = static_cast<long>(*v);
          if (!previous_segment && k != 0) {
            problems.push_back(pre + "must be 0 in the first row (the test starts on the loading path), got " + cells[c_segment]);
            row_ok = false;
          } else if (previous_segment && k != *previous_segment && k != *previous_segment + 1) {
            problems.push_back(pre + "must stay " + std::to_string(*previous_segment) + " or go to " +
                               std::to_string(*previous_segment + 1) +
                               " (segments follow one another: loading 0, unloading 1, reloading 2, ...), got " + cells[c_segment]);
            row_ok = false;
          } else {
            if (previous_segment && k != *previous_segment) {
              close_segment();
              // A new unloading: the reloading before it must have got back past its reversal.
              if (k % 2 == 1 && k >= 3 && !(max_strain > max_at_segment_start))
                problems.push_back(pre + segment_name(k - 1) + " ends at strain " + shortest(previous_strain ? previous_strain->second : 0.0) +
                                   ", not past its cycle's reversal strain " + shortest(max_at_segment_start) +
                                   ": reload past the reversal before unloading again");
              max_at_segment_start = max_strain;
              segment_rows = 0;
              segment_first_row = row;
            }
            if (!previous_segment) segment_first_row = row;
            segment = k;
            previous_segment = k;
            segment_known = true;
            ++segment_rows;
          }
        }
      } else {
        row_ok = false;
      }
    }
    const bool unloading = segment % 2 == 1;
    if (auto strain = values[c_strain]) {
      const double s = *strain;
      const std::string pre = at(row, c_strain + 1) + "axial_strain: ";
      if (s < 0.0) {
        problems.push_back(pre + "must be >= 0 (engineering strain, compression positive), got " + cells[c_strain]);
        row_ok = false;
      } else if (s >= limits.max_strain) {
        problems.push_back(pre + "must be < " + shortest(limits.max_strain) +
                           " (a strain, not a percentage), got " + cells[c_strain]);
        row_ok = false;
      }
      if (segment_known && previous_strain && (unloading ? !(s < previous_strain->second) : !(s > previous_strain->second))) {
        problems.push_back(pre + "must " + (unloading ? "decrease" : "increase") + " strictly" +
                           (has_segment ? " in " + segment_name(segment) : std::string()) + " (row " +
                           std::to_string(previous_strain->first) + " has " + shortest(previous_strain->second) + "), got " +
                           cells[c_strain]);
        row_ok = false;
      }
      previous_strain = {row, s};
      max_strain = std::max(max_strain, s);
    }
    if (auto stress = values[c_stress]) {
      const double s = *stress;
      const std::string pre = at(row, c_stress + 1) + "axial_stress_Pa: ";
      if (s < 0.0) {
        problems.push_back(pre + "must be >= 0 (total axial stress, compression positive), got " + cells[c_stress]);
        row_ok = false;
      } else if (s >= limits.max_stress_Pa) {
        problems.push_back(pre + "must be < " + shortest(limits.max_stress_Pa) + " Pa (is it in Pa?), got " +
                           cells[c_stress]);
        row_ok = false;
      } else if (confining_pressure_Pa > 0.0 && s < limits.min_stress_over_confining * confining_pressure_Pa) {
        problems.push_back(pre + "is below " + shortest(limits.min_stress_over_confining) +
                           " x the confining pressure " + shortest(confining_pressure_Pa) +
                           " Pa: give the total axial stress in Pa, not the deviator, got " + cells[c_stress]);
        row_ok = false;
      }
    }
    if (has_vol)
      if (auto vol = values[c_vol]; vol && std::fabs(*vol) >= limits.max_strain) {
        problems.push_back(at(row, c_vol + 1) + "volumetric_strain: must be in (-" + shortest(limits.max_strain) +
                           ", " + shortest(limits.max_strain) + "), got " + cells[c_vol]);
        row_ok = false;
      }
    const bool complete = values[c_strain] && values[c_stress] && (!has_vol || values[c_vol]);
    if (row_ok && complete)
      accepted.push_back({*values[c_strain], *values[c_stress], has_vol ? *values[c_vol] : 0.0, segment});
  }
  close_segment();
  if (rows < static_cast<std::size_t>(limits.min_rows))
    problems.push_back(display + ": has " + std::to_string(rows) + " data rows, needs at least " +
                       std::to_string(limits.min_rows));
  return curve_from_rows(accepted, has_vol);
}

Dataset load_dataset(const fs::path& folder, const DatasetLimits& limits) {
  std::vector<std::string> problems;
  const fs::path manifest_path = folder / "manifest.json";
  if (!fs::is_directory(folder)) throw DatasetError(folder, {folder.string() + ": not a folder"});
  if (!fs::is_regular_file(manifest_path))
    throw DatasetError(folder, {manifest_path.string() + ": missing (a dataset folder needs manifest.json)"});
  json manifest;
  try {
    manifest = io::read_json(manifest_path);
  } catch (const std::exception& e) {
    throw DatasetError(folder, {e.what()});
  }
  ParsedManifest parsed = parse_manifest(manifest, manifest_path.string(), problems, limits);
  std::set<fs::path> referenced;
  for (std::size_t i = 0; i < parsed.dataset.experiments.size(); ++i) {
    Experiment& x = parsed.dataset.experiments[i];
    if (!parsed.file_ok[i]) continue;
    const fs::path path = folder / x.file;
    referenced.insert(fs::weakly_canonical(path));
    if (!fs::is_regular_file(path)) {
      problems.push_back(manifest_path.string() + ": experiments[" + std::to_string(i) + "].file: " + path.string() +
                         " does not exist");
      continue;
    }
    std::string text;
    try {
      text = io::read_text(path);
    } catch (const std::exception& e) {
      problems.push_back(e.what());
      continue;
    }
    x.curve = parse_curve_csv(text, path.string(), x.confining_pressure_Pa, problems, limits);
    check_volumetric_uncertainty(x, i, manifest_path.string(), problems);
  }
  std::vector<fs::path> strays;
  for (const auto& entry : fs::directory_iterator(folder))
    if (entry.is_regular_file() && entry.path().extension() == ".csv" &&
        !referenced.count(fs::weakly_canonical(entry.path())))
      strays.push_back(entry.path());
  std::sort(strays.begin(), strays.end());
  for (const auto& s : strays)
    problems.push_back(s.string() + ": not named by any experiment in manifest.json (remove it or add an experiment)");
  if (!problems.empty()) throw DatasetError(folder, std::move(problems));
  parsed.dataset.folder = folder;
  return parsed.dataset;
}

json manifest_json(const Dataset& dataset) {
  json experiments = json::array();
  for (const auto& x : dataset.experiments) {
    json shape = {{"sphere_radius_m", x.shape.sphere_radius}};
    if (x.angles) {
      shape["angles"] = *x.angles;
    } else {
      json centers = json::array();
      for (const auto& c : x.shape.centers) centers.push_back({c.x(), c.y(), c.z()});
      shape["centers_m"] = centers;
    }
    json e = {{"id", x.id},
              {"shape", shape},
              {"confining_pressure_Pa", x.confining_pressure_Pa},
              {"n_particles", x.n_particles},
              {"strain_rate_per_s", x.strain_rate_per_s},
              {"file", x.file}};
    if (x.stress_uncertainty_Pa > 0.0) e["stress_uncertainty_Pa"] = x.stress_uncertainty_Pa;
    if (x.volumetric_strain_uncertainty > 0.0) e["volumetric_strain_uncertainty"] = x.volumetric_strain_uncertainty;
    if (x.initial_density) {
      const bool phi = x.initial_density->form == InitialDensity::Form::PackingFraction;
      const std::string key = phi ? "initial_packing_fraction" : "initial_void_ratio";
      e[key] = x.initial_density->value;
      e[key + "_uncertainty"] = x.initial_density->uncertainty;
    }
    if (!x.notes.empty()) e["notes"] = x.notes;
    experiments.push_back(e);
  }
  json j = {{"name", dataset.name}, {"units", "SI"}};
  if (!dataset.description.empty()) j["description"] = dataset.description;
  j["experiments"] = experiments;
  return j;
}

void write_curve_csv(const Curve& curve, std::ostream& out) {
  const bool vol = curve.has_volumetric_strain();
  const bool segments = !curve.cycles.empty();
  out << "axial_strain,axial_stress_Pa" << (vol ? ",volumetric_strain" : "") << (segments ? ",segment" : "") << '\n';
  long segment = 0;
  auto row = [&](double e, double s, const std::vector<double>& v, std::size_t i) {
    out << shortest(e) << ',' << shortest(s);
    if (vol) out << ',' << (i < v.size() ? shortest(v[i]) : std::string("0"));
    if (segments) out << ',' << segment;
    out << '\n';
  };
  std::size_t next = 0;  // next envelope point to write
  for (std::size_t k = 0; k < curve.cycles.size(); ++k) {
    const UnloadReloadCycle& c = curve.cycles[k];
    const auto it = std::find(curve.axial_strain.begin() + static_cast<std::ptrdiff_t>(next), curve.axial_strain.end(),
                              c.reversal_strain);
    if (it == curve.axial_strain.end())
      throw InputError("curve.cycles[" + std::to_string(k) + "].reversal_strain",
                       "must be a strain of the loading envelope (after the previous cycle)", to_message(c.reversal_strain));
    const auto reversal = static_cast<std::size_t>(it - curve.axial_strain.begin());
    for (; next <= reversal; ++next) row(curve.axial_strain[next], curve.axial_stress_Pa[next], curve.volumetric_strain, next);
    ++segment;
    for (std::size_t i = 0; i < c.unloading.size(); ++i)
      row(c.unloading.axial_strain[i], c.unloading.axial_stress_Pa[i], c.unloading.volumetric_strain, i);
    ++segment;
    for (std::size_t i = 0; i < c.reloading.size(); ++i)
      row(c.reloading.axial_strain[i], c.reloading.axial_stress_Pa[i], c.reloading.volumetric_strain, i);
  }
  for (; next < curve.size(); ++next) row(curve.axial_strain[next], curve.axial_stress_Pa[next], curve.volumetric_strain, next);
}

void write_dataset(const fs::path& folder, const Dataset& dataset) {
  std::vector<std::string> problems;
  const json manifest = manifest_json(dataset);
  const DatasetLimits limits;
  ParsedManifest parsed = parse_manifest(manifest, "manifest.json", problems, limits);
  std::vector<std::string> texts;
  for (std::size_t i = 0; i < dataset.experiments.size(); ++i) {
    const Experiment& x = dataset.experiments[i];
    try {
      texts.push_back(experiment_csv_text(x.curve));
    } catch (const InputError& e) {
      problems.push_back((x.file.empty() ? "(no file)" : x.file) + ": " + e.what());
      texts.emplace_back();
      continue;
    }
    Curve back = parse_curve_csv(texts.back(), x.file.empty() ? "(no file)" : x.file, x.confining_pressure_Pa,
                                 problems, limits);
    if (back.cycles.size() != x.curve.cycles.size())
      problems.push_back((x.file.empty() ? "(no file)" : x.file) + ": " + std::to_string(x.curve.cycles.size()) +
                         " unload-reload cycles given, " + std::to_string(back.cycles.size()) + " read back");
    parsed.dataset.experiments[i].curve = back;
    parsed.dataset.experiments[i].file = x.file;
    check_volumetric_uncertainty(parsed.dataset.experiments[i], i, "manifest.json", problems);
  }
  if (!problems.empty()) throw DatasetError(folder, std::move(problems));
  for (std::size_t i = 0; i < dataset.experiments.size(); ++i)
    io::write_text(folder / dataset.experiments[i].file, texts[i]);
  io::write_json(folder / "manifest.json", manifest);
}

}  // namespace granevo::calibration
