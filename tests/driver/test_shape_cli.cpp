#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "cli.hpp"

using granevo::testing::run_cli;
namespace fs = std::filesystem;

TEST_CASE("granevo shape prints centres and descriptors as JSON", "[unit][cli]") {
  const auto r = run_cli({"shape", "--angles", "0,0,1.0471975511965976,0,1.0471975511965976,1.2309594173407747", "--json"});
  REQUIRE(r.exit_code == 0);
  const auto j = nlohmann::json::parse(r.out);
  CHECK(j["centers"].size() == 4);
  CHECK(j["sum_dist_com"].get<double>() == Approx(std::sqrt(6.0)));
  CHECK(j["second_moment"].get<double>() == Approx(1.5));
  CHECK(j["contacts"].get<int>() == 6);
  const auto rod = nlohmann::json::parse(run_cli({"shape", "--shape", "rod3", "--radius", "2", "--json"}).out);
  CHECK(rod["centers"][2][2].get<double>() == Approx(8.0));
}

TEST_CASE("granevo shape writes STL and VTK", "[unit][cli]") {
  const fs::path dir = fs::temp_directory_path() / "granevo_shape_cli";
  fs::remove_all(dir);
  const auto r = run_cli({"shape", "--shape", "tetra", "--stl", (dir / "t.stl").string(), "--vtk", (dir / "t.vtk").string()});
  REQUIRE(r.exit_code == 0);
  CHECK(r.out.find("wrote STL") != std::string::npos);
  CHECK(fs::file_size(dir / "t.stl") > 10000);
  CHECK(fs::file_size(dir / "t.vtk") > 100);
  fs::remove_all(dir);
}

TEST_CASE("bad input gets a one-line error naming the argument and a non-zero exit", "[unit][cli]") {
  struct Case {
    std::vector<std::string> args;
    std::string names;
  };
  std::vector<Case> cases;
  cases.push_back({std::vector<std::string>{"shape", "--angles", "0,nan"}, "--angles[1]"});
  cases.push_back({std::vector<std::string>{"shape", "--angles", "0,inf"}, "--angles[1]"});
  cases.push_back({std::vector<std::string>{"shape", "--angles", "0,0,1"}, "even number"});
  cases.push_back({std::vector<std::string>{"shape", "--angles", "0,zero"}, "--angles[1]"});
  cases.push_back({std::vector<std::string>{"shape", "--shape", "rod3", "--radius", "0"}, "--radius"});
  cases.push_back({std::vector<std::string>{"shape", "--shape", "rod3", "--radius", "-1"}, "--radius"});
  cases.push_back({std::vector<std::string>{"shape", "--shape", "rod1"}, "N >= 2"});
  cases.push_back({std::vector<std::string>{"shape", "--shape", "blob"}, "'blob'"});
  cases.push_back({std::vector<std::string>{"shape"}, "--shape/--angles"});
  cases.push_back({std::vector<std::string>{"shape", "--shape", "tri", "--frobnicate"}, "--frobnicate"});
  cases.push_back({std::vector<std::string>{"frobnicate"}, "frobnicate"});
  for (const auto& c : cases) {
    INFO(c.args.back());
    const auto r = run_cli(c.args);
    CHECK(r.exit_code != 0);
    CHECK(r.exit_code < 128);  // an error, not a crash
    CHECK(r.err.find(c.names) != std::string::npos);
    CHECK(r.out.empty());
  }
  const auto r = run_cli({"shape", "--angles", "0,nan"});
  CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
}

TEST_CASE("--help describes every command and option", "[unit][cli]") {
  const auto top = run_cli({"--help"});
  CHECK(top.exit_code == 0);
  CHECK(top.out.find("shape") != std::string::npos);
  const auto shape = run_cli({"shape", "--help"});
  CHECK(shape.exit_code == 0);
  for (const char* option : {"--angles", "--shape", "--radius", "--json", "--stl", "--vtk"})
    CHECK(shape.out.find(option) != std::string::npos);
}
