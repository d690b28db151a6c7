// pagmo2's cmaes on the standard functions of `granevo bench functions`, with the same starts
// (x0 uniform in [0,1]^N drawn exactly as granevo draws it), sigma0 0.3, default lambda and
// target f <= 1e-10. Prints the same JSON keys (evaluations, median_evaluations).
//   pagmo_cmaes --function sphere --dim 10 --seeds 11
// Evaluations are counted like granevo's: at the end of the generation that first reaches
// the target. pagmo needs a population to start from; it holds lambda copies of x0 given
// with their value, which costs no evaluation, so pagmo's mean starts at x0. pagmo scales its
// initial covariance by the box width: the box [0,1]^N makes sigma0 = 0.3 absolute (the box is
// not enforced: force_bounds = false).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <pagmo/algorithms/cmaes.hpp>
#include <pagmo/population.hpp>
#include <pagmo/problem.hpp>
#include <random>
#include <string>
#include <vector>

namespace {

double sphere(const std::vector<double>& x) {
  double f = 0;
  for (double v : x) f += v * v;
  return f;
}

double ellipsoid(const std::vector<double>& x) {
  const auto n = x.size();
  double f = 0;
  for (std::size_t i = 0; i < n; ++i) f += std::pow(10.0, 6.0 * static_cast<double>(i) / static_cast<double>(n - 1)) * x[i] * x[i];
  return f;
}

double rosenbrock(const std::vector<double>& x) {
  double f = 0;
  for (std::size_t i = 0; i + 1 < x.size(); ++i) {
    const double a = x[i + 1] - x[i] * x[i], b = 1.0 - x[i];
    f += 100.0 * a * a + b * b;
  }
  return f;
}

struct Counter {
  unsigned long long evaluations = 0;
  long long first_hit = -1;
};

struct TestProblem {
  std::string function = "sphere";
  unsigned dim = 10;
  std::shared_ptr<Counter> counter = std::make_shared<Counter>();

  [[nodiscard]] double value(const std::vector<double>& x) const {
    if (function == "sphere") return sphere(x);
    if (function == "ellipsoid") return ellipsoid(x);
    return rosenbrock(x);
  }
  [[nodiscard]] pagmo::vector_double fitness(const pagmo::vector_double& x) const {
    const double f = value(x);
    ++counter->evaluations;
    if (f <= 1e-10 && counter->first_hit < 0) counter->first_hit = static_cast<long long>(counter->evaluations);
    return {f};
  }
  [[nodiscard]] std::pair<pagmo::vector_double, pagmo::vector_double> get_bounds() const {
    return {pagmo::vector_double(dim, 0.0), pagmo::vector_double(dim, 1.0)};
  }
};

/// granevo's opt::Rng::uniform() on mt19937_64(seed ^ 0x9E3779B97F4A7C15).
std::vector<double> start(unsigned dim, std::uint64_t seed) {
  std::mt19937_64 e(seed ^ 0x9E3779B97F4A7C15ULL);
  std::vector<double> x(dim);
  for (auto& v : x) v = static_cast<double>(e() >> 11) * 0x1.0p-53;
  return x;
}

}  // namespace

int main(int argc, char** argv) {
  std::string function = "sphere";
  unsigned dim = 10, seeds = 11;
  unsigned long long max_evals = 1000000;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i], v = argv[i + 1];
    if (k == "--function") function = v;
    else if (k == "--dim") dim = static_cast<unsigned>(std::stoul(v));
    else if (k == "--seeds") seeds = static_cast<unsigned>(std::stoul(v));
    else if (k == "--max-evals") max_evals = std::stoull(v);
    else {
      std::cerr << "pagmo_cmaes: unknown option " << k << '\n';
      return 2;
    }
  }
  if (function != "sphere" && function != "ellipsoid" && function != "rosenbrock") {
    std::cerr << "pagmo_cmaes: --function must be sphere, ellipsoid or rosenbrock\n";
    return 2;
  }
  const unsigned lambda = 4 + static_cast<unsigned>(std::floor(3.0 * std::log(static_cast<double>(dim))));
  nlohmann::json evaluations = nlohmann::json::array(), x0_first = nlohmann::json::array();
  std::vector<double> hits;
  for (unsigned s = 1; s <= seeds; ++s) {
    TestProblem tp;
    tp.function = function;
    tp.dim = dim;
    const auto counter = tp.counter;
    const std::vector<double> x0 = start(dim, s);
    x0_first.push_back(x0[0]);
    pagmo::population pop(pagmo::problem(tp), 0u, s);
    const double f0 = tp.value(x0);
    for (unsigned k = 0; k < lambda; ++k) pop.push_back(x0, {f0});
    // One generation per evolve(); memory = true keeps the distribution between calls;
    // ftol = xtol = 0 leaves the stopping to the target and the budget.
    pagmo::cmaes algo(1u, -1, -1, -1, -1, 0.3, 0.0, 0.0, true, false, s);
    while (counter->first_hit < 0 && counter->evaluations < max_evals) pop = algo.evolve(pop);
    if (counter->first_hit >= 0) {
      const auto at_generation_end = static_cast<double>((counter->first_hit + lambda - 1) / lambda * lambda);
      hits.push_back(at_generation_end);
      evaluations.push_back(at_generation_end);
    } else {
      evaluations.push_back(nullptr);
    }
  }
  std::vector<double> sorted = hits;
  std::sort(sorted.begin(), sorted.end());
  nlohmann::json median = nullptr;
  if (!sorted.empty()) {
    const std::size_t h = sorted.size() / 2;
    median = sorted.size() % 2 ? sorted[h] : 0.5 * (sorted[h - 1] + sorted[h]);
  }
  const nlohmann::json out = {{"benchmark", "functions"},
                              {"optimizer", "pagmo2 cmaes (Debian libpagmo-dev)"},
                              {"function", function},
                              {"dim", dim},
                              {"seeds", seeds},
                              {"sigma0", 0.3},
                              {"lambda", lambda},
                              {"target", 1e-10},
                              {"evaluations", evaluations},
                              {"successes", hits.size()},
                              {"median_evaluations", median},
                              {"min_evaluations", sorted.empty() ? nlohmann::json(nullptr) : nlohmann::json(sorted.front())},
                              {"max_evaluations", sorted.empty() ? nlohmann::json(nullptr) : nlohmann::json(sorted.back())},
                              {"x0_first", x0_first}};
  std::cout << out.dump(2) << '\n';
  return 0;
}
