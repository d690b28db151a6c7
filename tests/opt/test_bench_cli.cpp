#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <nlohmann/json.hpp>

#include "cli.hpp"

using granevo::testing::run_cli;

TEST_CASE("bench cli: functions prints evaluations per seed and their median", "[unit]") {
  const auto r = run_cli({"bench", "functions", "--function", "sphere", "--dim", "4", "--seeds", "3", "--json"});
  REQUIRE(r.exit_code == 0);
  const auto j = nlohmann::json::parse(r.out);
  REQUIRE(j["evaluations"].size() == 3);
  std::vector<double> e;
  for (const auto& v : j["evaluations"]) e.push_back(v.get<double>());
  std::sort(e.begin(), e.end());
  CHECK(j["median_evaluations"].get<double>() == e[1]);
  CHECK(j["lambda"] == 8);
  CHECK(e[1] > 200);  // 4-D sphere from sigma0 0.3 to 1e-10 takes ~500 evaluations
  CHECK(e[1] < 1000);
}

TEST_CASE("bench cli: clusters reports the success probability on the triangle", "[unit]") {
  const auto r = run_cli({"bench", "clusters", "--objective", "sum-dist", "--n", "3", "--seeds", "4", "--restarts",
                          "ipop", "--budget", "20000", "--json"});
  REQUIRE(r.exit_code == 0);
  const auto j = nlohmann::json::parse(r.out);
  CHECK(j["success_probability"] == 1.0);
  CHECK(j["best_value"].get<double>() == Approx(std::sqrt(3.0)).epsilon(1e-10));
  CHECK(j["median_evaluations"].get<double>() > 0);
}

TEST_CASE("bench cli: bad arguments name the option", "[unit]") {
  auto r = run_cli({"bench", "functions", "--function", "sphère", "--dim", "4"});
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("--function: must be one of sphere, ellipsoid, rosenbrock") != std::string::npos);
  r = run_cli({"bench", "clusters", "--objective", "sum-dist", "--n", "13", "--seeds", "1"});
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("--n: must be a sphere count with a known optimum for sum-dist, got 13") != std::string::npos);
  r = run_cli({"bench", "functions", "--function", "sphere", "--dim", "4", "--variant", "half"});
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("--variant: must be one of full, active, rank-mu, got 'half'") != std::string::npos);
}
