#include <catch2/catch.hpp>
#include <filesystem>

#include "granevo/error.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
namespace fs = std::filesystem;

TEST_CASE("number lists parse and name the bad item", "[unit][io]") {
  CHECK(io::parse_number_list("0, 1.5,-2e-1", "--angles") == std::vector<double>{0, 1.5, -0.2});
  CHECK(io::parse_number_list("", "--angles").empty());
  CHECK_THROWS_WITH(io::parse_number_list("0,x,1", "--angles"), Catch::Contains("--angles[1]") && Catch::Contains("'x'"));
  CHECK_THROWS_WITH(io::parse_number_list("0,nan", "--angles"), Catch::Contains("--angles[1]") && Catch::Contains("finite"));
  CHECK_THROWS_WITH(io::parse_number_list("0,inf", "--angles"), Catch::Contains("finite"));
  CHECK_THROWS_WITH(io::parse_number_list("0,1,", "--angles"), Catch::Contains("--angles[2]"));
  CHECK_THROWS_WITH(io::parse_number_list("1 2", "--angles"), Catch::Contains("'1 2'"));
}

TEST_CASE("files are written atomically and read back, JSON errors name the place", "[unit][io]") {
  const fs::path dir = fs::temp_directory_path() / "granevo_test_files";
  fs::remove_all(dir);
  io::write_json(dir / "sub" / "a.json", {{"x", 1}});
  CHECK(io::read_json(dir / "sub" / "a.json")["x"] == 1);
  for (const auto& entry : fs::directory_iterator(dir / "sub")) CHECK(entry.path().filename() == "a.json");
  io::write_text(dir / "bad.json", "{\n  \"x\": 1,\n  \"y\": ]\n}\n");
  CHECK_THROWS_WITH(io::read_json(dir / "bad.json"), Catch::Contains("bad.json:3:"));
  CHECK_THROWS_AS(io::read_json(dir / "missing.json"), io::IoError);
  fs::remove_all(dir);
}
