#include "granevo/geometry/shapes.hpp"

#include <cmath>
#include <stdexcept>

#include "granevo/error.hpp"
#include "granevo/geometry/descriptors.hpp"

namespace granevo::geometry {

Blueprint trimer(double bond_angle_rad) {
  if (!(bond_angle_rad >= M_PI / 3.0 - 1e-12 && bond_angle_rad <= M_PI + 1e-12))
    throw InputError("bond_angle", "must be in [pi/3, pi] rad (triangle to rod)", to_message(bond_angle_rad));
  // The middle sphere is the origin; sphere 1 on +z, sphere 2 at the bond angle from it.
  // Below pi/3 the ray would meet sphere 1 first and build another shape.
  return Blueprint::from_angles({0.0, 0.0, std::max(bond_angle_rad, M_PI / 3.0), 0.0});
}

namespace {

int parse_count(const std::string& text, const std::string& name) {
  std::size_t used = 0;
  int n = 0;
  try {
    n = std::stoi(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || text.empty()) throw InputError("shape", "'rodN' needs an integer N", "'" + name + "'");
  return n;
}

}  // namespace

Blueprint named_shape(const std::string& name) {
  if (name == "sphere") return Blueprint();
  if (name == "dimer") return Blueprint::zeros(2);
  if (name == "rod3") return Blueprint::zeros(3);
  if (name == "tri") return trimer(M_PI / 3.0);
  if (name == "tetra") return Blueprint::from_angles({0, 0, M_PI / 3, 0, M_PI / 3, std::acos(1.0 / 3.0)});
  if (name.rfind("rod", 0) == 0) {
    const int n = parse_count(name.substr(3), name);
    if (n < 2) throw InputError("shape", "'rodN' needs N >= 2", "'" + name + "'");
    return Blueprint::zeros(n);
  }
  if (name.rfind("trimer:", 0) == 0) {
    std::size_t used = 0;
    double degrees = 0.0;
    const std::string value = name.substr(7);
    try {
      degrees = std::stod(value, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != value.size() || value.empty())
      throw InputError("shape", "'trimer:ALPHA' needs a bond angle in degrees", "'" + name + "'");
    return trimer(degrees * M_PI / 180.0);
  }
  std::string names;
  for (const auto& n : shape_names()) names += (names.empty() ? "" : ", ") + n;
  throw InputError("shape", "must be one of " + names, "'" + name + "'");
}

std::vector<Removal> distinct_removals(const Cluster& cluster, double tolerance) {
  validate_cluster(cluster, 1e-7);
  std::vector<Removal> out;
  for (int k = 0; k < cluster.size(); ++k) {
    Cluster rest{cluster.sphere_radius, {}};
    for (int i = 0; i < cluster.size(); ++i)
      if (i != k) rest.centers.push_back(cluster.centers[i]);
    try {
      validate_cluster(rest, 1e-7);
    } catch (const InputError&) {
      continue;  // removing k splits the particle
    }
    bool known = false;
    for (auto& r : out)
      if (shape_distance(r.cluster, rest) <= tolerance * cluster.diameter()) {
        r.removed.push_back(k);
        known = true;
        break;
      }
    if (!known) out.push_back({std::move(rest), {k}});
  }
  return out;
}

std::vector<std::string> shape_names() {
  return {"sphere", "dimer", "rod3", "tri", "tetra", "rodN", "trimer:ALPHA"};
}

}  // namespace granevo::geometry
