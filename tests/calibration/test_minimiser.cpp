// The injected minimisers: the 1-D line search and CMA-ES through granevo::opt's ask/tell.
#include <catch2/catch.hpp>
#include <algorithm>
#include <cmath>
#include <random>

#include "granevo/calibration/minimiser.hpp"
#include "granevo/error.hpp"

using namespace granevo;
using namespace granevo::calibration;

namespace {

// A batch objective that counts evaluations and batches.
struct Counted {
  std::function<double(const std::vector<double>&)> f;
  int evaluations = 0, batches = 0;
  BatchObjective batch() {
    return [this](const std::vector<std::vector<double>>& xs) {
      ++batches;
      std::vector<double> out;
      for (const auto& x : xs) {
        ++evaluations;
        out.push_back(f(x));
      }
      return out;
    };
  }
};

}  // namespace

TEST_CASE("line search finds a 1-D minimum within its budget", "[unit][calibration]") {
  Counted c{[](const std::vector<double>& x) { return (x[0] - 0.37) * (x[0] - 0.37); }};
  const MinimiserResult r = line_search(c.batch(), {0.1}, 10);
  CHECK(r.best_x[0] == Approx(0.37).margin(0.02));
  CHECK(r.evaluations == c.evaluations);
  CHECK(c.evaluations <= 10);
  CHECK(c.batches == 1 + (c.evaluations - 4));  // grid of 3 + x0 in one batch, then one point per batch

  // A monotone objective: the best point is the bound, and the search refines towards it.
  Counted m{[](const std::vector<double>& x) { return -x[0]; }};
  const MinimiserResult e = line_search(m.batch(), {0.0}, 8);
  CHECK(e.best_x[0] == 1.0);

  // Never more than the budget, even below the grid size.
  Counted small{[](const std::vector<double>& x) { return x[0]; }};
  (void)line_search(small.batch(), {0.5}, 2);
  CHECK(small.evaluations == 2);
  CHECK_THROWS_AS(line_search(small.batch(), {0.5, 0.5}, 4), InputError);
}

TEST_CASE("CMA-ES through ask/tell spends exactly its budget and converges on a 2-D bowl", "[unit][calibration]") {
  Counted c{[](const std::vector<double>& x) { return std::pow(x[0] - 0.3, 2) + std::pow(x[1] - 0.7, 2); }};
  MinimiserOptions o;
  o.kind = MinimiserKind::Cmaes;
  const MinimiserResult r = make_minimiser(o)(c.batch(), {0.0, 0.0}, 120);
  CHECK(c.evaluations == 120);
  CHECK(r.evaluations == 120);
  CHECK(c.batches == 20);  // lambda = 4 + floor(3 ln 2) = 6 per generation
  CHECK(r.best_x[0] == Approx(0.3).margin(0.03));
  CHECK(r.best_x[1] == Approx(0.7).margin(0.03));
  // Outside the box the objective is evaluated clamped, plus a penalty: the result is inside.
  Counted edge{[](const std::vector<double>& x) { return -x[0] - x[1]; }};
  const MinimiserResult b = cmaes_search(edge.batch(), {0.5, 0.5}, 60);
  CHECK(b.best_x[0] <= 1.0);
  CHECK(b.best_x[1] <= 1.0);
  CHECK(b.best_x[0] + b.best_x[1] > 1.4);  // well on the way from the start (sum 1) to the corner (2)
  // Deterministic: the same objective gives the same points.
  Counted again{c.f};
  CHECK(make_minimiser(o)(again.batch(), {0.0, 0.0}, 120).best_x == r.best_x);
}

TEST_CASE("auto picks the line search for one parameter, line refuses two", "[unit][calibration]") {
  Counted one{[](const std::vector<double>& x) { return std::abs(x[0] - 0.5); }};
  (void)make_minimiser({})(one.batch(), {0.0}, 6);
  CHECK(one.batches == 4);  // the grid of 3 (x0 = 0 is on it), then one refinement per batch
  CHECK(one.evaluations == 6);
  MinimiserOptions o;
  o.kind = MinimiserKind::Line;
  Counted two{[](const std::vector<double>&) { return 0.0; }};
  CHECK_THROWS_WITH(make_minimiser(o)(two.batch(), {0.0, 0.0}, 6), Catch::Contains("line works on one parameter"));
  CHECK_THROWS_WITH(parse_minimiser_kind("nelder-mead", "--minimiser"), Catch::Contains("--minimiser: must be auto, cmaes or line"));
  o.grid_points = 1;
  CHECK_THROWS_WITH(o.validate(), Catch::Contains("minimiser.grid_points"));
}

// Why one parameter gets the line search: with the budgets a DEM calibration affords (6-10
// evaluations) CMA-ES (lambda = 4 in 1-D) has run two generations, still adapting its step,
// while the grid + golden section has bracketed the minimum. Noisy quadratics, 200 optima.
TEST_CASE("for one parameter and a small budget the line search beats CMA-ES", "[unit][calibration]") {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> where(0.05, 0.95);
  std::normal_distribution<double> noise(0.0, 0.01);
  std::vector<double> line_err, cma_err;
  MinimiserOptions co;
  co.kind = MinimiserKind::Cmaes;
  for (int t = 0; t < 200; ++t) {
    const double a = where(rng);
    auto f = [&](const std::vector<double>& x) { return (x[0] - a) * (x[0] - a) + noise(rng); };
    Counted l{f}, c{f};
    line_err.push_back(std::abs(make_minimiser({})(l.batch(), {0.0}, 8).best_x[0] - a));
    co.seed = static_cast<std::uint64_t>(t + 1);
    cma_err.push_back(std::abs(make_minimiser(co)(c.batch(), {0.0}, 8).best_x[0] - a));
  }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  INFO("median |x - optimum|: line " << median(line_err) << ", CMA-ES " << median(cma_err));
  CHECK(median(line_err) < 0.6 * median(cma_err));
  CHECK(median(line_err) < 0.1);
}
