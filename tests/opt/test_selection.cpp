#include <catch2/catch.hpp>
#include <cmath>

#include "granevo/error.hpp"
#include "granevo/opt/cmaes.hpp"
#include "granevo/opt/optimizer.hpp"
#include "granevo/opt/selection.hpp"

using namespace granevo::opt;

TEST_CASE("racing asks for more packings exactly where the selection boundary is uncertain", "[unit][opt]") {
  // Four candidates, mu = 2: boundary halfway between the 2nd and 3rd means, (2 + 3) / 2 = 2.5.
  const std::vector<std::vector<double>> values = {{1.0}, {2.0}, {3.0}, {10.0}};
  RacingOptions o;
  o.max_replicates = 4;
  o.confidence_z = 1.0;
  CHECK(racing_candidates(values, 2, 0.6, o) == std::vector<int>{1, 2});  // |2 - 2.5|, |3 - 2.5| < 0.6
  CHECK(racing_candidates(values, 2, 0.4, o).empty());                     // decided at this noise
  CHECK(racing_candidates(values, 2, 2.0, o) == std::vector<int>{0, 1, 2});
  // More values shrink a candidate's interval: with 4 values (sd / 2 = 0.3) candidate 1 is decided.
  const std::vector<std::vector<double>> more = {{1.0}, {2.0, 2.0, 2.0, 2.0}, {3.0}, {10.0}};
  CHECK(racing_candidates(more, 2, 0.6, o) == std::vector<int>{2});
  o.max_replicates = 1;
  CHECK(racing_candidates(values, 2, 0.6, o).empty());  // nobody may get a second value
  // A failed candidate (no value) is never raced and does not move the boundary.
  const std::vector<std::vector<double>> failed = {{1.0}, {}, {2.0}, {3.0}, {10.0}};
  o.max_replicates = 4;
  CHECK(racing_candidates(failed, 2, 0.6, o) == std::vector<int>{2, 3});
  CHECK_THROWS_AS(racing_candidates(values, 4, 0.6, o), granevo::InputError);
}

TEST_CASE("pooled noise and the final ranking's probability statement", "[unit][opt]") {
  CHECK(pooled_noise_sd({{1.0, 3.0}, {5.0}, {2.0, 4.0, 6.0}}) == Approx(std::sqrt((2.0 + 8.0) / (1 + 2))));
  CHECK(pooled_noise_sd({{1.0}, {2.0}}) == 0.0);
  // Two finalists, 4 values each, pooled sd 1: se = 0.5 each, gap 1 -> P = Phi(1 / sqrt(0.5)).
  const FinalRanking r = rank_final({{3, 4, 5, 4}, {2, 3, 4, 3}, {}});
  CHECK(r.winner == 1);
  CHECK(r.runner_up == 0);
  CHECK(r.order == std::vector<int>{1, 0});
  CHECK(r.pooled_sd == Approx(std::sqrt(2.0 / 3.0)));
  const double se = std::sqrt(2.0 / 3.0) / 2.0;
  CHECK(r.probability_winner_better == Approx(normal_cdf(1.0 / std::hypot(se, se))));
  CHECK(normal_cdf(0.0) == Approx(0.5));
  CHECK(normal_cdf(1.0) == Approx(0.841344746));
  CHECK(rank_final({{1.0, 2.0}}).probability_winner_better == 1.0);  // a single finalist
}

TEST_CASE("mirrored sampling: candidates in pairs about the mean, bit-identical resume", "[unit][opt]") {
  Options o;
  o.mirrored = true;
  o.lambda = 7;  // an odd lambda ends with an unpaired candidate
  o.sigma0 = 0.4;
  o.stop.max_evaluations = 700;
  const Eigen::VectorXd x0 = Eigen::VectorXd::Constant(5, 0.7);
  CmaEs es(o, x0);
  const auto xs = es.ask();
  REQUIRE(xs.size() == 7);
  for (int k = 0; k + 1 < 7; k += 2) CHECK((xs[k] + xs[k + 1] - 2.0 * es.mean()).norm() < 1e-14);
  CHECK((xs[6] + xs[5] - 2.0 * es.mean()).norm() > 1e-3);
  CHECK(Options::from_json(o.to_json()).mirrored);
  // The sphere still converges with mirrored pairs.
  const Summary s = minimize([](const Eigen::VectorXd& x) { return x.squaredNorm(); }, x0, 0.4, o);
  CHECK(s.best_f < 1e-6);
  // Restored halfway, the run continues exactly.
  auto a = make_optimizer(o, x0);
  for (int g = 0; g < 30; ++g) {
    const auto b = a->ask();
    std::vector<double> f;
    for (const auto& x : b) f.push_back(x.squaredNorm());
    a->tell(b, f);
  }
  auto b = restore_optimizer(a->state());
  for (int g = 0; g < 30; ++g) {
    const auto xa = a->ask(), xb = b->ask();
    REQUIRE(xa == xb);
    std::vector<double> f;
    for (const auto& x : xa) f.push_back(x.squaredNorm());
    a->tell(xa, f);
    b->tell(xb, f);
  }
  Options bad = o;
  bad.algorithm = Algorithm::RandomSearch;
  CHECK_THROWS_WITH(bad.validate(5, "optimizer"), Catch::Contains("optimizer.mirrored"));
}
