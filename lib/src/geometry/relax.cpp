#include "granevo/geometry/relax.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "granevo/error.hpp"

namespace granevo::geometry {
namespace {

using Eigen::MatrixXd;
using Eigen::Vector3d;
using Eigen::VectorXd;

/// Centres in units of d, as one vector of 3n coordinates.
VectorXd pack(const Cluster& c) {
  VectorXd x(3 * c.size());
  for (int i = 0; i < c.size(); ++i) x.segment<3>(3 * i) = c.centers[i] / c.diameter();
  return x;
}

Cluster unpack(const VectorXd& x, double sphere_radius) {
  Cluster c{sphere_radius, {}};
  const double d = 2.0 * sphere_radius;
  for (Eigen::Index i = 0; i < x.size() / 3; ++i) c.centers.emplace_back(x.segment<3>(3 * i) * d);
  return c;
}

Vector3d centre(const VectorXd& x, int n) {
  Vector3d com = Vector3d::Zero();
  for (int i = 0; i < n; ++i) com += x.segment<3>(3 * i);
  return com / n;
}

/// The objective (unit d) and, when asked, its gradient and Hessian.
double objective(GeometricObjective o, const VectorXd& x, int n, VectorXd* grad, MatrixXd* hess) {
  const Vector3d com = centre(x, n);
  double f = 0.0;
  if (o == GeometricObjective::SecondMoment) {
    for (int i = 0; i < n; ++i) {
      const Vector3d r = x.segment<3>(3 * i) - com;
      f += r.squaredNorm();
      if (grad) grad->segment<3>(3 * i) += 2.0 * r;  // the COM terms sum to zero
    }
    if (hess)
      for (int k = 0; k < n; ++k)
        for (int l = 0; l < n; ++l)
          hess->block<3, 3>(3 * k, 3 * l) += 2.0 * ((k == l ? 1.0 : 0.0) - 1.0 / n) * Eigen::Matrix3d::Identity();
    return f;
  }
  // sum-dist: f = sum |r_i|, r_i = c_i - com. grad_k = u_k - mean(u); with
  // P_i = (I - u_i u_i^T) / |r_i|: H_kl = delta_kl P_k - (P_k + P_l) / n + sum_i P_i / n^2.
  // The descent sees |r| as sqrt(|r|^2 + eps^2), eps = 1e-9 d, so a sphere at the COM (a
  // kink of f) has a finite Hessian; relax_compact reports the exact f of its result.
  std::vector<Vector3d> u(n);
  std::vector<Eigen::Matrix3d> P(n);
  Vector3d u_mean = Vector3d::Zero();
  Eigen::Matrix3d P_sum = Eigen::Matrix3d::Zero();
  for (int i = 0; i < n; ++i) {
    const Vector3d r = x.segment<3>(3 * i) - com;
    constexpr double eps2 = 1e-18;
    const double len = std::sqrt(r.squaredNorm() + eps2);
    f += len;
    u[i] = r / len;
    P[i] = (Eigen::Matrix3d::Identity() - r * r.transpose() / (len * len)) / len;
    u_mean += u[i] / n;
    P_sum += P[i];
  }
  if (grad)
    for (int k = 0; k < n; ++k) grad->segment<3>(3 * k) += u[k] - u_mean;
  if (hess)
    for (int k = 0; k < n; ++k)
      for (int l = 0; l < n; ++l)
        hess->block<3, 3>(3 * k, 3 * l) += (k == l ? P[k] : Eigen::Matrix3d::Zero()) - (P[k] + P[l]) / n + P_sum / (n * n);
  return f;
}

/// Augmented-Lagrangian terms of the contacts g_ij = 1 - r_ij <= 0 with multipliers lambda and
/// penalty K: sum (max(0, lambda + K g)^2 - lambda^2) / (2K), exact Hessian.
double contact_terms(const VectorXd& x, int n, const MatrixXd& lambda, double K, VectorXd* grad, MatrixXd* hess) {
  double e = 0.0;
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j) {
      const Vector3d dx = x.segment<3>(3 * i) - x.segment<3>(3 * j);
      const double r = dx.norm();
      const double l = lambda(i, j);
      const double force = std::max(0.0, l + K * (1.0 - r));
      e += (force * force - l * l) / (2.0 * K);
      if (force <= 0.0 || r <= 0.0) continue;
      const Vector3d u = dx / r;
      if (grad) {
        grad->segment<3>(3 * i) -= force * u;
        grad->segment<3>(3 * j) += force * u;
      }
      if (hess) {
        // d^2/dc_i^2 of psi(g(r)): K u u^T + force * d^2 g, d^2 g = -(I - u u^T) / r.
        const Eigen::Matrix3d b = K * u * u.transpose() - force * (Eigen::Matrix3d::Identity() - u * u.transpose()) / r;
        hess->block<3, 3>(3 * i, 3 * i) += b;
        hess->block<3, 3>(3 * j, 3 * j) += b;
        hess->block<3, 3>(3 * i, 3 * j) -= b;
        hess->block<3, 3>(3 * j, 3 * i) -= b;
      }
    }
  return e;
}

double max_overlap(const VectorXd& x, int n) {
  double worst = 0.0;
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j)
      worst = std::max(worst, 1.0 - (x.segment<3>(3 * i) - x.segment<3>(3 * j)).norm());
  return worst;
}

}  // namespace

RelaxResult relax_compact(const Cluster& start, GeometricObjective o, const RelaxOptions& options) {
  if (o != GeometricObjective::SumDist && o != GeometricObjective::SecondMoment)
    throw InputError("objective", "must be sum-dist or second-moment for a compact relaxation", "'" + to_string(o) + "'");
  if (!(std::isfinite(start.sphere_radius) && start.sphere_radius > 0.0))
    throw InputError("sphere_radius", "must be finite and > 0", to_message(start.sphere_radius));
  if (start.centers.empty()) throw InputError("centers", "must hold at least one sphere", "none");
  for (int i = 0; i < start.size(); ++i)
    if (!start.centers[i].allFinite())
      throw InputError("centers[" + std::to_string(i) + "]", "must be finite", to_message(start.centers[i].transpose()));
  const int n = start.size();
  const int dim = 3 * n;
  RelaxResult result;
  VectorXd x = pack(start);
  MatrixXd lambda = MatrixXd::Zero(n, n);
  double K = 1e2;
  double mu = 1e-8;
  int iterations = 0;
  const auto energy = [&](const VectorXd& y, VectorXd* g, MatrixXd* h) {
    ++result.evaluations;
    if (g) result.evaluations += dim;
    return objective(o, y, n, g, h) + contact_terms(y, n, lambda, K, g, h);
  };
  // Outer loop: penalty stages K = 1e2 .. 1e6, then multiplier updates at 1e6 until the
  // contacts are exact; inner loop: damped Newton with a backtracking line search.
  for (int outer = 0; outer < 40 && iterations < options.max_iterations; ++outer) {
    for (int inner = 0; inner < 60 && iterations < options.max_iterations; ++inner) {
      ++iterations;
      VectorXd g = VectorXd::Zero(dim);
      MatrixXd h = MatrixXd::Zero(dim, dim);
      const double e0 = energy(x, &g, &h);
      VectorXd p;
      for (int tries = 0; tries < 30; ++tries) {
        Eigen::LLT<MatrixXd> llt(h + mu * MatrixXd::Identity(dim, dim));
        if (llt.info() == Eigen::Success) {
          p = llt.solve(-g);
          if (p.allFinite() && g.dot(p) < 0) break;
        }
        p.resize(0);
        mu = std::max(mu * 10.0, 1e-10);
      }
      if (p.size() == 0) break;
      double t = 1.0, e1 = e0;
      bool accepted = false;
      for (int ls = 0; ls < 40; ++ls) {
        e1 = energy(x + t * p, nullptr, nullptr);
        if (e1 <= e0 + 1e-4 * t * g.dot(p)) {
          accepted = true;
          break;
        }
        t *= 0.5;
      }
      if (!accepted) {
        mu *= 10.0;
        if (mu > 1e8) break;
        continue;
      }
      x += t * p;
      mu = std::max(mu * 0.3, 1e-12);
      double largest = 0.0;
      for (int i = 0; i < n; ++i) largest = std::max(largest, (t * p.segment<3>(3 * i)).norm());
      if (largest < options.step_tolerance || (e0 - e1 <= 1e-16 * std::abs(e0) && largest < 1e-9)) break;
    }
    // Multiplier update; after the penalty stages, stop once the contacts are exact.
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j) {
        const double r = (x.segment<3>(3 * i) - x.segment<3>(3 * j)).norm();
        lambda(i, j) = std::max(0.0, lambda(i, j) + K * (1.0 - r));
      }
    if (K < 1e6) K *= 10.0;
    else if (max_overlap(x, n) < 1e-14) break;
  }
  // Remove what overlap is left (~1e-14 d) by a uniform stretch about the COM, so the
  // result is a valid cluster; the objective changes by the same relative amount.
  const double overlap = max_overlap(x, n);
  if (overlap > 0.0) {
    const Vector3d com = centre(x, n);
    const double s = 1.0 / (1.0 - overlap);
    for (int i = 0; i < n; ++i) x.segment<3>(3 * i) = com + s * (x.segment<3>(3 * i) - com);
  }
  result.cluster = unpack(x, start.sphere_radius);
  result.value = geometric_objective(o, result.cluster);
  ++result.evaluations;
  result.iterations = iterations;
  result.contacts = static_cast<int>(contact_pairs(result.cluster).size());
  return result;
}

RelaxResult polish_compact(const Cluster& start, GeometricObjective o, const PolishOptions& options) {
  if (o != GeometricObjective::SumDist && o != GeometricObjective::SecondMoment)
    throw InputError("objective", "must be sum-dist or second-moment for a compact polish", "'" + to_string(o) + "'");
  const GeometricObjective other =
      o == GeometricObjective::SumDist ? GeometricObjective::SecondMoment : GeometricObjective::SumDist;
  long evaluations = 0;
  RelaxResult best = relax_compact(start, o, options.relax);
  evaluations += best.evaluations;
  auto consider = [&](RelaxResult r) {
    evaluations += r.evaluations;
    if (r.value < best.value) best = std::move(r);
  };
  if (best.value > options.target) {
    const RelaxResult via = relax_compact(start, other, options.relax);
    evaluations += via.evaluations;
    consider(relax_compact(via.cluster, o, options.relax));
  }
  // Zero-temperature basin hopping, with its own reproducible generator (53-bit uniforms).
  std::uint64_t state = options.seed * 0x9e3779b97f4a7c15ULL + 0x5851f42d4c957f2dULL;
  auto uniform = [&] {
    state += 0x9e3779b97f4a7c15ULL;
    std::uint64_t z = state;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    return static_cast<double>(z >> 11) * 0x1.0p-53;
  };
  const double d = start.diameter();
  for (int h = 0; h < options.hops && best.value > options.target; ++h) {
    Cluster kicked = best.cluster;
    for (auto& c : kicked.centers) {
      Vector3d v;
      do v = Vector3d(2 * uniform() - 1, 2 * uniform() - 1, 2 * uniform() - 1);
      while (v.squaredNorm() > 1.0);
      c += options.kick * d * v;
    }
    consider(relax_compact(kicked, o, options.relax));
  }
  best.evaluations = evaluations;
  return best;
}

namespace {

struct PairSet {
  std::vector<std::pair<int, int>> pairs;
  [[nodiscard]] bool has(int i, int j) const {
    return std::find(pairs.begin(), pairs.end(), std::make_pair(i, j)) != pairs.end();
  }
};

/// Gauss-Newton with minimum-norm steps on r_ij = 1 for the pairs in `closed`, adding any
/// other pair that comes to overlap. Returns true when every residual is below 1e-13.
bool close_pairs(VectorXd& x, int n, PairSet& closed) {
  for (int it = 0; it < 200; ++it) {
    // Pairs that overlap join the closed set (they touch in the result).
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j)
        if (!closed.has(i, j) && (x.segment<3>(3 * i) - x.segment<3>(3 * j)).norm() < 1.0 - 1e-13)
          closed.pairs.emplace_back(i, j);
    const int m = static_cast<int>(closed.pairs.size());
    VectorXd res(m);
    MatrixXd J = MatrixXd::Zero(m, 3 * n);
    for (int k = 0; k < m; ++k) {
      const auto [i, j] = closed.pairs[k];
      const Vector3d dx = x.segment<3>(3 * i) - x.segment<3>(3 * j);
      const double r = dx.norm();
      res[k] = r - 1.0;
      J.block<1, 3>(k, 3 * i) = dx.transpose() / r;
      J.block<1, 3>(k, 3 * j) = -dx.transpose() / r;
    }
    if (res.cwiseAbs().maxCoeff() < 1e-13) return true;
    const MatrixXd A = J * J.transpose() + 1e-14 * MatrixXd::Identity(m, m);
    const VectorXd step = -J.transpose() * A.ldlt().solve(res);
    if (!step.allFinite()) return false;
    x += step;
  }
  return false;
}

}  // namespace

SnapResult snap_contacts(const Cluster& cluster, double gap_fraction) {
  if (!(gap_fraction >= 0.0 && gap_fraction <= 1.0))
    throw InputError("gap_fraction", "must be in [0, 1]", to_message(gap_fraction));
  validate_cluster(cluster);
  SnapResult result;
  result.cluster = cluster;
  result.contacts_before = result.contacts_after = static_cast<int>(contact_pairs(cluster).size());
  const int n = cluster.size();
  if (gap_fraction == 0.0 || n < 3) return result;
  const VectorXd x0 = pack(cluster);
  PairSet contacts, near;
  std::vector<double> gaps;
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j) {
      const double r = (x0.segment<3>(3 * i) - x0.segment<3>(3 * j)).norm();
      if (r <= 1.0 + kContactTolerance) contacts.pairs.emplace_back(i, j);
      else if (r < 1.0 + gap_fraction) {
        near.pairs.emplace_back(i, j);
        gaps.push_back(r - 1.0);
      }
    }
  // Widest gaps are given up first when the set cannot close.
  std::vector<int> by_gap(near.pairs.size());
  for (std::size_t k = 0; k < by_gap.size(); ++k) by_gap[k] = static_cast<int>(k);
  std::stable_sort(by_gap.begin(), by_gap.end(), [&](int a, int b) { return gaps[a] < gaps[b]; });
  for (std::size_t keep = by_gap.size(); keep > 0; --keep) {
    PairSet closed = contacts;
    for (std::size_t k = 0; k < keep; ++k) closed.pairs.push_back(near.pairs[by_gap[k]]);
    VectorXd x = x0;
    if (!close_pairs(x, n, closed)) continue;
    if (max_overlap(x, n) > 1e-12) continue;
    Cluster snapped = unpack(x, cluster.sphere_radius);
    // Connected and overlap-free by construction; validate to be sure before handing it on.
    try {
      validate_cluster(snapped);
    } catch (const InputError&) {
      continue;
    }
    const VectorXd shift = x - x0;
    Vector3d mean_shift = Vector3d::Zero();
    for (int i = 0; i < n; ++i) mean_shift += shift.segment<3>(3 * i) / n;
    for (int i = 0; i < n; ++i)
      result.max_displacement = std::max(result.max_displacement, (shift.segment<3>(3 * i) - mean_shift).norm());
    result.cluster = std::move(snapped);
    result.contacts_after = static_cast<int>(contact_pairs(result.cluster).size());
    result.changed = result.contacts_after > result.contacts_before;
    return result;
  }
  return result;
}

SnappedBlueprint snap_blueprint(const Blueprint& blueprint, double sphere_radius, double gap_fraction) {
  SnappedBlueprint out;
  out.blueprint = blueprint;
  out.cluster = build_cluster(blueprint, sphere_radius);
  out.contacts_before = out.contacts_after = static_cast<int>(contact_pairs(out.cluster).size());
  if (gap_fraction == 0.0) return out;
  const SnapResult s = snap_contacts(out.cluster, gap_fraction);
  if (!s.changed) return out;
  const Deconstruction d = deconstruct(s.cluster);
  if (!d.exact) {
    out.exact = false;  // kept unsnapped: no blueprint rebuilds the snapped shape
    return out;
  }
  out.blueprint = d.blueprint;
  out.cluster = build_cluster(d.blueprint, sphere_radius);
  out.contacts_after = static_cast<int>(contact_pairs(out.cluster).size());
  out.changed = out.contacts_after > out.contacts_before;
  return out;
}

}  // namespace granevo::geometry
