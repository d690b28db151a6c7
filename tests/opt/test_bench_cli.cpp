#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>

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

TEST_CASE("bench cli: with the polish, BIPOP solves the Sloane cases that defeat it alone", "[unit]") {
  // Sum of distances n = 9 and second moment n = 10: BIPOP alone reached 0.05 and 0.00 (20 seeds, 2e6 evaluations).
  for (const auto& [objective, n] : {std::pair<std::string, int>{"sum-dist", 9}, {"second-moment", 10}}) {
    const auto r = run_cli({"bench", "clusters", "--objective", objective, "--n", std::to_string(n), "--seeds", "4",
                            "--restarts", "bipop", "--json"});
    REQUIRE(r.exit_code == 0);
    const auto j = nlohmann::json::parse(r.out);
    INFO(objective << " n = " << n);
    CHECK(j["success_probability"] == 1.0);
    CHECK(j["polish"] == "relax");
    CHECK(j["budget"] == 1000000);
    for (const auto& run : j["runs"]) {
      CHECK(run["evaluations"].get<long>() <= 1000000 + 200000);  // the budget, overshot by at most a batch or a polish
      CHECK(run["polish_evaluations"].get<long>() > 0);           // the polish's descents are paid for
    }
  }
  const auto alone = run_cli({"bench", "clusters", "--objective", "sum-dist", "--n", "9", "--seeds", "2", "--restarts",
                              "none", "--polish", "none", "--json"});
  REQUIRE(alone.exit_code == 0);
  CHECK(nlohmann::json::parse(alone.out)["runs"][0]["polish_evaluations"] == 0);
}

TEST_CASE("bench cli: bad arguments name the option", "[unit]") {
  auto r = run_cli({"bench", "functions", "--function", "sphère", "--dim", "4"});
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("--function: must be one of sphere, ellipsoid, rosenbrock") != std::string::npos);
  r = run_cli({"bench", "clusters", "--objective", "sum-dist", "--n", "13", "--seeds", "1"});
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("--n: must be a sphere count with a known optimum for sum-dist, got 13") != std::string::npos);
  r = run_cli({"bench", "clusters", "--objective", "sum-dist", "--n", "5", "--polish", "anneal"});
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("--polish: must be relax or none, got 'anneal'") != std::string::npos);
  r = run_cli({"bench", "functions", "--function", "sphere", "--dim", "4", "--variant", "half"});
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("--variant: must be one of full, active, rank-mu, got 'half'") != std::string::npos);
}
