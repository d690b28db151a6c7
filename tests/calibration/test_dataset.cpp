#include <catch2/catch.hpp>
#include <algorithm>
#include <cmath>
#include <filesystem>

#include "granevo/calibration/dataset.hpp"
#include "granevo/geometry/descriptors.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
using namespace granevo::calibration;
namespace fs = std::filesystem;

namespace {
const fs::path kData = fs::path(GRANEVO_SOURCE_DIR) / "tests" / "data" / "datasets";

fs::path scratch(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("granevo_cal_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::vector<std::string> problems_of(const fs::path& folder) {
  try {
    (void)load_dataset(folder);
  } catch (const DatasetError& e) {
    return e.problems();
  }
  return {};
}

bool has_problem(const std::vector<std::string>& problems, const std::string& start, const std::string& words) {
  return std::any_of(problems.begin(), problems.end(), [&](const std::string& p) {
    return p.find(start) != std::string::npos && p.find(words) != std::string::npos;
  });
}
}  // namespace

TEST_CASE("a good dataset loads with every field", "[unit][calibration]") {
  const Dataset d = load_dataset(kData / "good");
  CHECK(d.name == "fixture-good");
  CHECK(!d.description.empty());
  REQUIRE(d.experiments.size() == 3);
  const Experiment& rod = d.experiment("rod3_p040k");
  CHECK(rod.confining_pressure_Pa == 40000);
  CHECK(rod.n_particles == 300);
  CHECK(rod.shape.size() == 3);
  CHECK(rod.curve.size() == 21);
  CHECK(rod.curve.axial_strain[1] == 0.002);
  CHECK(!rod.curve.has_volumetric_strain());
  CHECK(!rod.angles);

  const Experiment& tri = d.experiment("tri_p085k");
  REQUIRE(tri.angles);
  CHECK(tri.shape.size() == 3);
  const auto desc = geometry::describe(tri.shape);
  CHECK(desc.contacts == 3);  // the angles build a triangle
  CHECK(tri.shape.sphere_radius == 0.0025);
  CHECK(tri.stress_uncertainty_Pa == 500);
  CHECK(tri.notes.find("triangle") != std::string::npos);

  const Experiment& dimer = d.experiment("dimer_p170k");
  CHECK(dimer.curve.has_volumetric_strain());
  CHECK(dimer.curve.volumetric_strain.size() == 21);
  CHECK(dimer.volumetric_strain_uncertainty == 1e-4);
  CHECK(dimer.strain_rate_per_s == 0.5);
  CHECK_THROWS_AS(d.experiment("nope"), InputError);
}

TEST_CASE("a broken dataset reports every problem with file, row and column", "[unit][calibration]") {
  const fs::path dir = kData / "broken";
  const auto p = problems_of(dir);
  const std::string m = (dir / "manifest.json").string() + ": ";
  const std::string a = (dir / "a.csv").string(), b = (dir / "b.csv").string(), dcsv = (dir / "d.csv").string();
  INFO([&] { std::string s; for (const auto& x : p) s += x + "\n"; return s; }());
  CHECK(p.size() == 23);
  // manifest
  CHECK(has_problem(p, m + "comment:", "unknown key"));
  CHECK(has_problem(p, m + "units:", "\"cgs\""));
  CHECK(has_problem(p, m + "experiments[0].confining_pressure_Pa:", "must be > 0"));
  CHECK(has_problem(p, m + "experiments[1].id:", "duplicate of experiments[0].id"));
  CHECK(has_problem(p, m + "experiments[1].shape.centers_m:", "overlap"));
  CHECK(has_problem(p, m + "experiments[1].temperature_K:", "unknown key"));
  CHECK(has_problem(p, m + "experiments[2].shape.centers_m:", "not a valid particle"));
  CHECK(has_problem(p, m + "experiments[2].n_particles:", "whole number"));
  CHECK(has_problem(p, m + "experiments[2].file:", "missing.csv does not exist"));
  CHECK(has_problem(p, m + "experiments[3].strain_rate_per_s:", "missing"));
  // a.csv: one problem per row, at the right cell
  CHECK(has_problem(p, a + ":3:2: axial_stress_Pa:", "not a number, got 'abc'"));
  CHECK(has_problem(p, a + ":4:3:", "row has 2 cells, the header has 3"));
  CHECK(has_problem(p, a + ":5:1: axial_strain:", "must increase strictly (row 4 has 0.002), got 0.0015"));
  CHECK(has_problem(p, a + ":6:2: axial_stress_Pa:", "must be finite, got 'nan'"));
  CHECK(has_problem(p, a + ":7:2: axial_stress_Pa:", "must be >= 0"));
  CHECK(has_problem(p, a + ":8:3: volumetric_strain:", "got 1.5"));
  // b.csv: header problems
  CHECK(has_problem(p, b + ":1:2: header:", "duplicate column 'axial_strain' (first in column 1)"));
  CHECK(has_problem(p, b + ":1:3: header:", "unknown column 'stress'"));
  CHECK(has_problem(p, b + ":1: header:", "missing column 'axial_stress_Pa'"));
  // d.csv: a deviator given as stress, a percentage given as strain, then going back
  CHECK(has_problem(p, dcsv + ":3:2: axial_stress_Pa:", "not the deviator"));
  CHECK(has_problem(p, dcsv + ":4:1: axial_strain:", "not a percentage"));
  CHECK(has_problem(p, dcsv + ":6:1: axial_strain:", "(row 4 has 1.5)"));
  CHECK(has_problem(p, (dir / "stray.csv").string() + ":", "not named by any experiment"));

  // The exception's message lists them all, one per line after a header line.
  try {
    (void)load_dataset(dir);
    FAIL("no error");
  } catch (const InputError& e) {
    const std::string what = e.what();
    CHECK(std::count(what.begin(), what.end(), '\n') == 23);
    CHECK(what.find("23 problems") != std::string::npos);
  }
}

TEST_CASE("missing folder, manifest or bad JSON are dataset errors", "[unit][calibration]") {
  CHECK_THROWS_AS(load_dataset(kData / "does_not_exist"), DatasetError);
  const fs::path dir = scratch("badjson");
  CHECK_THROWS_WITH(load_dataset(dir), Catch::Contains("manifest.json: missing"));
  io::write_text(dir / "manifest.json", "{\"name\": \"x\",\n \"units\": }\n");
  CHECK_THROWS_WITH(load_dataset(dir), Catch::Contains("manifest.json:2:"));
  io::write_text(dir / "manifest.json", R"({"name": "x", "units": "SI", "experiments": []})");
  CHECK_THROWS_WITH(load_dataset(dir), Catch::Contains("experiments: must be a non-empty array"));
  fs::remove_all(dir);
}

TEST_CASE("write_dataset round-trips exactly and refuses what would not load", "[unit][calibration]") {
  Dataset d = load_dataset(kData / "good");
  d.experiments[0].curve.axial_stress_Pa[3] = 40123.456789012345;  // needs 17 digits
  d.experiments[2].curve.volumetric_strain[5] = -1.0 / 3.0;
  const fs::path dir = scratch("roundtrip");
  write_dataset(dir, d);
  const Dataset back = load_dataset(dir);
  REQUIRE(back.experiments.size() == d.experiments.size());
  for (std::size_t i = 0; i < d.experiments.size(); ++i) {
    const auto& x = d.experiments[i];
    const auto& y = back.experiments[i];
    CHECK(y.id == x.id);
    CHECK(y.curve.axial_strain == x.curve.axial_strain);
    CHECK(y.curve.axial_stress_Pa == x.curve.axial_stress_Pa);
    CHECK(y.curve.volumetric_strain == x.curve.volumetric_strain);
    CHECK(y.confining_pressure_Pa == x.confining_pressure_Pa);
    CHECK(y.angles == x.angles);
    REQUIRE(y.shape.size() == x.shape.size());
    for (int k = 0; k < x.shape.size(); ++k) CHECK((y.shape.centers[k] - x.shape.centers[k]).norm() == 0.0);
    CHECK(y.stress_uncertainty_Pa == x.stress_uncertainty_Pa);
    CHECK(y.notes == x.notes);
  }
  CHECK(back.description == d.description);

  Dataset bad = d;
  bad.experiments[1].id = bad.experiments[0].id;
  bad.experiments[2].curve.axial_strain[4] = bad.experiments[2].curve.axial_strain[3];
  try {
    write_dataset(scratch("refused"), bad);
    FAIL("no error");
  } catch (const DatasetError& e) {
    CHECK(e.problems().size() == 2);
    CHECK(has_problem(e.problems(), "experiments[1].id", "duplicate"));
    CHECK(has_problem(e.problems(), "dimer_p170k.csv:6:1: axial_strain:", "must increase strictly"));
  }
  fs::remove_all(dir);
}

TEST_CASE("CSV parsing: blank lines, CRLF, plus signs and too few rows", "[unit][calibration]") {
  std::vector<std::string> problems;
  const Curve c = parse_curve_csv("axial_strain, axial_stress_Pa\r\n0,1000\r\n\r\n+0.001,1100\r\n0.002,1200\r\n", "x.csv",
                                  1000, problems);
  CHECK(problems.empty());
  CHECK(c.axial_strain == std::vector<double>{0, 0.001, 0.002});
  (void)parse_curve_csv("axial_strain,axial_stress_Pa\n0,1000\n", "y.csv", 1000, problems);
  REQUIRE(problems.size() == 1);
  CHECK(problems[0] == "y.csv: has 1 data rows, needs at least 3");
  problems.clear();
  CHECK(parse_curve_csv("\xEF\xBB\xBF" "axial_strain,axial_stress_Pa\n0,1000\n0.1,1100\n0.2,1200\n", "bom.csv", 1000, problems).size() == 3);
  CHECK(problems.empty());
  (void)parse_curve_csv("axial_strain;axial_stress_Pa\n0;1000\n", "semi.csv", 1000, problems);
  CHECK(problems.front() == "semi.csv:1: header: columns must be separated by commas, not semicolons");
  problems.clear();
  (void)parse_curve_csv("", "z.csv", 1000, problems);
  REQUIRE(problems.size() == 1);
  CHECK(problems[0].rfind("z.csv:1: header:", 0) == 0);
}

TEST_CASE("initial densities and unload-reload cycles load from the manifest and a segment column", "[unit][calibration]") {
  const Dataset d = load_dataset(kData / "cycles");
  const Experiment& tri = d.experiment("tri_p085k");
  REQUIRE(tri.initial_density);
  CHECK(tri.initial_density->form == InitialDensity::Form::PackingFraction);
  CHECK(tri.initial_density->packing_fraction() == 0.53);
  CHECK(tri.initial_density->packing_fraction_uncertainty() == 0.003);
  CHECK(tri.initial_density->void_ratio() == Approx(1.0 / 0.53 - 1.0));
  // The envelope: segment 0 up to the reversal, then the reloading segment's rows past it.
  REQUIRE(tri.curve.size() == 7 + 14);
  CHECK(tri.curve.axial_strain[6] == 0.003);
  CHECK(tri.curve.axial_strain[7] == 0.0035);
  for (std::size_t i = 1; i < tri.curve.size(); ++i) CHECK(tri.curve.axial_strain[i] > tri.curve.axial_strain[i - 1]);
  REQUIRE(tri.curve.cycles.size() == 1);
  const UnloadReloadCycle& c = tri.curve.cycles[0];
  CHECK(c.reversal_strain == 0.003);
  CHECK(c.reversal_stress_Pa == 161500.0);
  CHECK(c.unloading.axial_strain == std::vector<double>{0.0029, 0.0028, 0.0027, 0.0026, 0.0025});
  CHECK(c.reloading.axial_strain == std::vector<double>{0.0026, 0.0027, 0.0028, 0.0029, 0.003});
  CHECK(c.lowest_strain() == 0.0025);
  CHECK(c.amplitude() == Approx(0.0005));
  CHECK_NOTHROW(validate_curve(tri.curve, "tri"));
  // Its points, reversal first, and the modulus of the loop's axis (1e8 down, 0.95e8 up).
  const CyclePoints p = cycle_points(c, tri.confining_pressure_Pa);
  CHECK(p.axial_strain.size() == 11);
  CHECK(p.deviator_Pa.front() == Approx(161500.0 - 85000.0));

  const Experiment& rod = d.experiment("rod3_p040k");
  REQUIRE(rod.initial_density);
  CHECK(rod.initial_density->form == InitialDensity::Form::VoidRatio);
  CHECK(rod.initial_density->packing_fraction() == Approx(1.0 / 1.95));
  CHECK(rod.initial_density->packing_fraction_uncertainty() == Approx(0.02 / (1.95 * 1.95)));
  CHECK(rod.curve.cycles.empty());
  CHECK(rod.curve.has_volumetric_strain());
}

TEST_CASE("initial density and segment problems are reported with file, key, row and column", "[unit][calibration]") {
  const fs::path dir = kData / "broken_prep";
  const auto p = problems_of(dir);
  const std::string m = (dir / "manifest.json").string() + ": ";
  const std::string seg = (dir / "seg.csv").string();
  INFO([&] { std::string s; for (const auto& x : p) s += x + "\n"; return s; }());
  CHECK(p.size() == 12);
  CHECK(has_problem(p, m + "experiments[0]:", "initial_packing_fraction or initial_void_ratio (e = 1/phi - 1), not both"));
  CHECK(has_problem(p, m + "experiments[1].initial_packing_fraction:", "not a percentage"));
  CHECK(has_problem(p, m + "experiments[1].initial_packing_fraction_uncertainty:", "< 0.1"));
  CHECK(has_problem(p, m + "experiments[2].initial_packing_fraction_uncertainty:", "missing"));
  CHECK(has_problem(p, m + "experiments[3].initial_void_ratio_uncertainty:", "given without initial_void_ratio"));
  CHECK(has_problem(p, m + "experiments[4].initial_void_ratio_uncertainty:", "as a packing fraction"));
  CHECK(has_problem(p, seg + ":2:3: segment:", "must be 0 in the first row"));
  CHECK(has_problem(p, seg + ":5:3: segment:", "unloading segment 1 has 1 row, needs at least 2"));
  CHECK(has_problem(p, seg + ":8:1: axial_strain:", "must decrease strictly in unloading segment 3 (row 7 has 0.002), got 0.0021"));
  CHECK(has_problem(p, seg + ":11:3: segment:", "reloading segment 4 ends at strain 0.0019, not past its cycle's reversal strain 0.0021"));
  CHECK(has_problem(p, seg + ":13:3: segment:", "must stay 5 or go to 6"));
  CHECK(has_problem(p, seg + ":14:3: segment:", "whole number"));
}

TEST_CASE("write_dataset round-trips cycles and initial densities exactly", "[unit][calibration]") {
  Dataset d = load_dataset(kData / "cycles");
  d.experiments[0].curve.cycles[0].reloading.axial_stress_Pa[2] = 1.0 / 7.0 * 1e6;  // 17 digits
  const fs::path dir = scratch("roundtrip_cycles");
  write_dataset(dir, d);
  const Dataset back = load_dataset(dir);
  for (std::size_t i = 0; i < d.experiments.size(); ++i) {
    const auto& x = d.experiments[i];
    const auto& y = back.experiments[i];
    CHECK(y.initial_density == x.initial_density);
    CHECK(y.curve.axial_strain == x.curve.axial_strain);
    CHECK(y.curve.axial_stress_Pa == x.curve.axial_stress_Pa);
    REQUIRE(y.curve.cycles.size() == x.curve.cycles.size());
    for (std::size_t k = 0; k < x.curve.cycles.size(); ++k) {
      const auto &a = x.curve.cycles[k], &b = y.curve.cycles[k];
      CHECK(b.reversal_strain == a.reversal_strain);
      CHECK(b.reversal_stress_Pa == a.reversal_stress_Pa);
      CHECK(b.unloading.axial_strain == a.unloading.axial_strain);
      CHECK(b.unloading.axial_stress_Pa == a.unloading.axial_stress_Pa);
      CHECK(b.reloading.axial_strain == a.reloading.axial_strain);
      CHECK(b.reloading.axial_stress_Pa == a.reloading.axial_stress_Pa);
    }
  }
  // The void ratio stays a void ratio in the manifest.
  const auto manifest = io::read_json(dir / "manifest.json");
  CHECK(manifest["experiments"][1].contains("initial_void_ratio"));
  CHECK_FALSE(manifest["experiments"][1].contains("initial_packing_fraction"));
  // A reversal that is not a point of the envelope cannot be written as segments.
  Dataset bad = d;
  bad.experiments[0].curve.cycles[0].reversal_strain = 0.00301;
  CHECK_THROWS_WITH(write_dataset(scratch("refused_cycles"), bad), Catch::Contains("reversal_strain"));
  fs::remove_all(dir);
}
