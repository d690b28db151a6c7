// The fitnesses a configuration can name.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <ctime>

#include "granevo/campaign/campaign.hpp"
#include "granevo/error.hpp"
#include "granevo/geometry/cluster.hpp"
#include "granevo/geometry/descriptors.hpp"
#include "granevo/geometry/objectives.hpp"
#include "granevo/opt/rng.hpp"
#include "granevo/splitmix.hpp"

namespace granevo::campaign {

namespace {

/// A geometric benchmark objective on unit-diameter spheres. The value is the quantity the
/// user reads (for max-sum-dist the sum itself; the campaign negates it for the optimiser).
class GeometricFitness : public Fitness {
public:
  explicit GeometricFitness(const Objective& objective) : objective_(objective) {}

  [[nodiscard]] TaskResult evaluate(const Task& task) const override {
    TaskResult r;
    r.id = task.id;
    const auto wall0 = std::chrono::steady_clock::now();
    const std::clock_t cpu0 = std::clock();
    try {
      const auto cluster = geometry::build_cluster(geometry::Blueprint::from_angles(task.x), 0.5);
      const double raw = geometry::geometric_objective(objective_.geometric, cluster);
      r.value = objective_.geometric == geometry::GeometricObjective::MaxSumDist ? -raw : raw;
      r.ok = true;
    } catch (const std::exception& e) {
      r.message = e.what();
    }
    r.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
    r.core_seconds = static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC;
    return r;
  }
  [[nodiscard]] nlohmann::json describe() const override {
    return {{"kind", "geometric"}, {"objective", objective_.name}};
  }

private:
  Objective objective_;
};

/// "surrogate-stiffest": a noisy test function shaped like the DEM modulus (docs/optimizer.md,
/// "Noise-aware selection"). With r = (S - S_min) / (S_rod - S_min) in [0, 1] from the second
/// moment S of the shape (S_min the most compact n-cluster, S_rod the straight rod), the
/// noise-free modulus is E_rod + (E_top - E_rod)(1 - r^p), E_top = 57 MPa, E_rod = 47 MPa, p = 3:
/// flat within 1 MPa over the compact half, falling to the rod, as the trimer landscape
/// measured at 200 clumps (docs/triaxial.md). Each evaluation multiplies it by 1 + cv N(0,1),
/// N drawn from the seed and the blueprint's bits: independent between shapes even with the
/// same seed (as measured for the DEM: the seed explains ~1 % of the packing noise), and the
/// same for the same shape and seed (a resumed campaign sees the same values).
class SurrogateFitness : public Fitness {
public:
  SurrogateFitness(int n_spheres, double noise_cv, double exponent) : noise_cv_(noise_cv), exponent_(exponent) {
    const auto s_min = geometry::known_optimum(geometry::GeometricObjective::SecondMoment, n_spheres);
    if (n_spheres < 3 || !s_min)
      throw InputError("n_spheres", "must be in [3, 12] for objective surrogate-stiffest (a known most compact cluster)",
                       std::to_string(n_spheres));
    s_min_ = *s_min;
    s_rod_ = n_spheres * (static_cast<double>(n_spheres) * n_spheres - 1.0) / 12.0;
  }

  [[nodiscard]] double noise_free(const std::vector<double>& angles) const {
    const auto cluster = geometry::build_cluster(geometry::Blueprint::from_angles(angles), 0.5);
    const double r = std::clamp((geometry::second_moment(cluster) - s_min_) / (s_rod_ - s_min_), 0.0, 1.0);
    return kRod + (kTop - kRod) * (1.0 - std::pow(r, exponent_));
  }

  [[nodiscard]] TaskResult evaluate(const Task& task) const override {
    TaskResult r;
    r.id = task.id;
    try {
      const double truth = noise_free(task.x);
      std::uint64_t h = splitmix64(task.seed);
      for (double a : task.x) {
        std::uint64_t bits = 0;
        std::memcpy(&bits, &a, sizeof bits);
        h = splitmix64(h ^ bits);
      }
      opt::Rng rng(h);
      r.value = truth * (1.0 + noise_cv_ * rng.normal());
      r.ok = true;
      r.details = {{"noise_free_Pa", truth}};
    } catch (const std::exception& e) {
      r.message = e.what();
    }
    return r;
  }
  [[nodiscard]] nlohmann::json describe() const override {
    return {{"kind", "surrogate"}, {"noise_cv", noise_cv_}, {"exponent", exponent_}, {"top_Pa", kTop}, {"rod_Pa", kRod}};
  }

private:
  static constexpr double kTop = 57e6, kRod = 47e6;
  double noise_cv_;
  double exponent_;
  double s_min_ = 0, s_rod_ = 1;
};

}  // namespace

std::unique_ptr<Fitness> make_dem_fitness(const CampaignConfig& config, const std::filesystem::path& dir);

std::unique_ptr<Fitness> make_fitness(const CampaignConfig& config, const std::filesystem::path& dir) {
  const Objective objective = config.objective();
  if (config.dem()) return make_dem_fitness(config, dir);
  if (objective.surrogate) return std::make_unique<SurrogateFitness>(config.n_spheres, config.fitness.surrogate_noise_cv, config.fitness.surrogate_exponent);
  for (const auto& o : config.objectives())
    if (o.surrogate) return std::make_unique<SurrogateFitness>(config.n_spheres, config.fitness.surrogate_noise_cv, config.fitness.surrogate_exponent);
  return std::make_unique<GeometricFitness>(objective);
}

}  // namespace granevo::campaign
