#include "granevo/dem/deck.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "granevo/error.hpp"
#include "granevo/geometry/descriptors.hpp"
#include "granevo/geometry/rigid_body.hpp"
#include "granevo/geometry/shapes.hpp"
#include "granevo/seeds.hpp"

namespace granevo::dem {

// ---------------------------------------------------------------------------------------------
// Particle

Particle Particle::from_blueprint(const geometry::Blueprint& blueprint) {
  return Particle(geometry::build_cluster(blueprint, 0.5));
}

Particle Particle::from_shape(const std::string& name) { return from_blueprint(geometry::named_shape(name)); }

void Particle::validate() const { geometry::validate_cluster(cluster); }

// ---------------------------------------------------------------------------------------------
// Cell

namespace {

// Largest distance of a sphere centre from the clump's centre of mass, in cluster units.
double centre_spread(const geometry::Cluster& c) {
  const Eigen::Vector3d com = geometry::center_of_mass(c);
  double r = 0;
  for (const auto& x : c.centers) r = std::max(r, (x - com).norm());
  return r;
}

// Number fractions of the size classes (mass fractions over clump mass ~ scale^3).
std::vector<double> number_fractions(const std::vector<SizeClass>& sizes) {
  std::vector<double> n;
  double total = 0;
  for (const auto& s : sizes) n.push_back(s.mass_fraction / (s.scale * s.scale * s.scale)), total += n.back();
  for (double& v : n) v /= total;
  return n;
}

// The empirical limit of fix insert/pack here: it stops placing clumps once their actual
// solid fraction (at insertion radius) reaches about 0.10-0.13.
constexpr double kInsertionSolidFractionLimit = 0.09;

}  // namespace

Eigen::Vector2d plate_normal(int i, int plates) {
  const double t = 2.0 * M_PI * i / plates;
  return {std::cos(t), std::sin(t)};
}

std::vector<double> polygon_sides(const std::vector<double>& r) {
  const int n = static_cast<int>(r.size());
  const double a = 2.0 * M_PI / n;
  double mean = 0;
  for (double x : r) mean += x / n;
  const double floor = 0.01 * 2.0 * mean * std::tan(M_PI / n);
  std::vector<double> sides(n);
  for (int i = 0; i < n; ++i)
    sides[i] = std::max(floor, (r[(i + n - 1) % n] + r[(i + 1) % n] - 2.0 * r[i] * std::cos(a)) / std::sin(a));
  return sides;
}

double polygon_area(const std::vector<double>& r) {
  const auto sides = polygon_sides(r);
  double area = 0;
  for (std::size_t i = 0; i < r.size(); ++i) area += 0.5 * r[i] * sides[i];
  return area;
}

CellDesign design_cell(const TriaxialProtocol& p, const Particle& particle, double insertion_fraction) {
  CellDesign c;
  c.plates = p.walls.lateral_plates;
  const double R = p.particles.sphere_radius_m;
  const int n_spheres = particle.spheres();
  const auto fractions = number_fractions(p.particles.size_distribution);
  double mean_volume = 0, largest_scale = 0, smallest_scale = 1e300;
  for (std::size_t k = 0; k < fractions.size(); ++k) {
    const double s = p.particles.size_distribution[k].scale;
    mean_volume += fractions[k] * n_spheres * 4.0 / 3.0 * M_PI * std::pow(R * s, 3);
    largest_scale = std::max(largest_scale, s);
    smallest_scale = std::min(smallest_scale, s);
  }
  c.clump_volume_m3 = mean_volume;
  c.clump_mass_kg = mean_volume * p.particles.density_kg_per_m3;
  c.solid_volume_m3 = mean_volume * p.particles.count;
  c.smallest_sphere_radius_m = R * smallest_scale;

  const double k = c.plates * std::tan(M_PI / c.plates);  // polygon area = k a^2
  const double f0 = p.packing.initial_radius_fraction;
  double phi = insertion_fraction > 0 ? insertion_fraction : p.packing.insertion_packing_fraction;
  phi = std::min(phi, kInsertionSolidFractionLimit / (f0 * f0 * f0));
  c.insertion_fraction = phi;

  const double final_volume = c.solid_volume_m3 / p.packing.assumed_packing_fraction;
  c.final_apothem_m = std::cbrt(final_volume / (2.0 * p.packing.aspect_ratio * k));
  c.final_height_m = 2.0 * p.packing.aspect_ratio * c.final_apothem_m;
  const double cell_volume = c.solid_volume_m3 / phi;
  c.apothem_m = std::cbrt(cell_volume / (2.0 * p.packing.aspect_ratio * k));
  c.height_m = 2.0 * p.packing.aspect_ratio * c.apothem_m;

  const double spread = centre_spread(particle.cluster) * (R / particle.cluster.sphere_radius) * largest_scale;
  const double bound = spread + f0 * R * largest_scale;
  c.bounding_fraction = p.particles.count * 4.0 / 3.0 * M_PI * bound * bound * bound / cell_volume;

  const double a_max = 1.05 * c.apothem_m;
  c.plate_half_width_m = 1.25 * a_max * std::tan(M_PI / c.plates);
  c.plate_zlo_m = -0.05 * c.height_m;
  c.plate_zhi_m = 1.05 * c.height_m;
  c.platen_half_width_m = 1.1 * a_max / std::cos(M_PI / c.plates);
  c.box_half_width_m = 1.2 * std::max(c.platen_half_width_m, std::hypot(a_max, c.plate_half_width_m));
  c.box_zlo_m = -0.1 * c.height_m;
  c.box_zhi_m = 1.1 * c.height_m;
  const double margin = 0.02 * R;
  c.insert_radius_m = c.apothem_m - margin;
  c.insert_zlo_m = margin;
  c.insert_zhi_m = c.height_m - margin;
  return c;
}

// ---------------------------------------------------------------------------------------------
// Seeds and servo gains

DeckSeeds derive_seeds(std::uint64_t seed, int attempt) {
  const auto s = seeds::deck(seed, attempt);  // granevo/seeds.hpp derives every seed
  return {s[0], s[1], s[2]};
}

double servo_admittance(const TriaxialProtocol& p, double area) {
  const double R = p.particles.sphere_radius_m;
  const double contacts = std::max(1.0, area / (2.0 * M_PI * R * R));
  const double k_wall = p.normal_stiffness_N_per_m() * p.walls.stiffness_factor;
  const double gamma_wall = p.damping_Ns_per_m() * p.walls.damping_factor;
  // The plate's force answers its motion through springs and dashpots at once: with the
  // velocity set each step from the force (v' = G (F* - F), F = n (k x + gamma v)), the loop
  // is stable for G n gamma < 1 and G n (k dt + 2 gamma) < 2 (Jury's test on its two
  // eigenvalues). The latter binds. The former bound, min(1 / (n k dt), 1 / (n gamma)), put the
  // default walls at 0.92 of the limit for n contacts: a plate with 1.4x the assumed contacts
  // (a crystallised layer of spheres, 1.8x; spheres wedged in a corner) oscillated in place.
  const double limit = 2.0 / (contacts * (k_wall * p.timestep() + 2.0 * gamma_wall));
  return p.servo.stability_fraction * limit;
}

// ---------------------------------------------------------------------------------------------
// Meshes

namespace {

void facet(std::ostream& out, const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d n = (b - a).cross(c - a).normalized();
  out << " facet normal " << n.x() << ' ' << n.y() << ' ' << n.z() << "\n  outer loop\n";
  for (const auto* v : {&a, &b, &c}) out << "   vertex " << v->x() << ' ' << v->y() << ' ' << v->z() << '\n';
  out << "  endloop\n endfacet\n";
}

std::string rectangle_stl(const std::string& name, const Eigen::Vector3d& center, const Eigen::Vector3d& u,
                          const Eigen::Vector3d& v, double hu, double hv) {
  std::ostringstream out;
  out.precision(17);
  const Eigen::Vector3d p0 = center - hu * u - hv * v, p1 = center + hu * u - hv * v, p2 = center + hu * u + hv * v,
                        p3 = center - hu * u + hv * v;
  out << "solid " << name << '\n';
  facet(out, p0, p1, p2);
  facet(out, p0, p2, p3);
  out << "endsolid " << name << '\n';
  return out.str();
}

}  // namespace

std::vector<std::pair<std::string, std::string>> cell_meshes(const CellDesign& c) {
  std::vector<std::pair<std::string, std::string>> meshes;
  const double zmid = 0.5 * (c.plate_zlo_m + c.plate_zhi_m), hz = 0.5 * (c.plate_zhi_m - c.plate_zlo_m);
  for (int i = 0; i < c.plates; ++i) {
    const Eigen::Vector2d n = plate_normal(i, c.plates);
    const Eigen::Vector3d normal(n.x(), n.y(), 0), tangent(-n.y(), n.x(), 0);
    const Eigen::Vector3d center(c.apothem_m * n.x(), c.apothem_m * n.y(), zmid);
    // u = tangent, v = +z gives the outward normal tangent x z = normal.
    meshes.emplace_back("side" + std::to_string(i) + ".stl",
                        rectangle_stl("side" + std::to_string(i), center, tangent, Eigen::Vector3d::UnitZ(),
                                      c.plate_half_width_m, hz));
  }
  const double h = c.platen_half_width_m;
  meshes.emplace_back("top.stl", rectangle_stl("top", {0, 0, c.height_m}, Eigen::Vector3d::UnitX(),
                                               Eigen::Vector3d::UnitY(), h, h));
  meshes.emplace_back("bottom.stl", rectangle_stl("bottom", {0, 0, 0}, Eigen::Vector3d::UnitX(),
                                                  Eigen::Vector3d::UnitY(), h, h));
  return meshes;
}

// ---------------------------------------------------------------------------------------------
// Template context

namespace {

std::string pair_matrix(double grain, double lateral, double platen) {
  // Rows/columns: 1 grain, 2 lateral plates, 3 platens. Wall-wall entries are never used.
  const std::string g = deck_number(grain), l = deck_number(lateral), q = deck_number(platen);
  return "peratomtypepair 3 " + g + " " + l + " " + q + " " + l + " " + l + " " + q + " " + q + " " + q + " " + q;
}

std::string property_spec(const PropertyValue& v) {
  return v.raw.empty() ? pair_matrix(v.grain, v.lateral_wall, v.platen) : v.raw;
}

std::string hook_text(const TriaxialProtocol& p, const std::string& hook) {
  std::string text;
  for (const auto& f : p.deck.fragments)
    if (f.hook == hook) text += f.text + (f.text.empty() || f.text.back() == '\n' ? "" : "\n");
  return text.empty() ? "# (no " + hook + " fragments)" : "# fragments at hook " + hook + "\n" + text;
}

std::string vec_text(const std::vector<double>& v) {
  std::string s;
  for (double x : v) s += (s.empty() ? "" : " ") + deck_number(x);
  return s;
}

}  // namespace

TemplateContext triaxial_context(const DeckInputs& in) {
  const TriaxialProtocol& p = in.protocol;
  const CellDesign& c = in.cell;
  if (in.run_dir.empty() || in.run_dir.find_first_of(" \t\n'\"") != std::string::npos)
    throw InputError("run_dir", "must be a path without spaces or quotes (LIGGGHTS splits arguments at spaces)",
                     "'" + in.run_dir + "'");
  TemplateContext t;
  const std::string mesh_dir = in.run_dir + "/mesh";
  const double R = p.particles.sphere_radius_m;
  const double f0 = p.packing.initial_radius_fraction;
  const double dt = p.timestep();
  const double p0 = p.loading.confining_pressure_Pa;

  t.set("run_dir", in.run_dir);
  t.set("box_half_width_m", c.box_half_width_m).set("box_zlo_m", c.box_zlo_m).set("box_zhi_m", c.box_zhi_m);
  t.set("skin_m", p.numerics.neighbor_skin_fraction * R).set("timestep_s", dt);
  t.set("neighbor_one", p.numerics.neighbor_max_per_atom).set("neighbor_page", 10 * p.numerics.neighbor_max_per_atom);

  // Contact law.
  std::string model = "model " + p.contact.normal_model + " tangential " + p.contact.tangential_model;
  if (!p.contact.cohesion_model.empty()) model += " cohesion " + p.contact.cohesion_model;
  if (!p.contact.rolling_model.empty()) model += " rolling_friction " + p.contact.rolling_model;
  t.set("pair_model", model).set("model_keywords", p.contact.model_keywords);
  const double kn = p.normal_stiffness_N_per_m(), kt = p.tangential_stiffness_N_per_m();
  const double kw = p.walls.stiffness_factor, gamma = p.damping_Ns_per_m(), gw = p.walls.damping_factor;
  std::map<std::string, PropertyValue> props{
      {"kn", {kn, kw * kn, kw * kn, {}}},
      {"kt", {kt, kw * kt, kw * kt, {}}},
      {"gamman_abs", {gamma, gw * gamma, gw * gamma, {}}},
      {"gammat_abs", {gamma, gw * gamma, gw * gamma, {}}},
      {"coefficientFriction", {p.contact.friction, p.walls.lateral_friction, p.walls.platen_friction, {}}},
  };
  for (const auto& [name, value] : p.contact.properties) props[name] = value;
  for (const auto& [name, value] : props)
    if (name != "coefficientFriction") t.add("properties", TemplateContext().set("name", name).set("spec", property_spec(value)));
  PropertyValue friction = props["coefficientFriction"];
  t.set("friction_spec", property_spec(friction));
  if (friction.raw.empty()) friction.grain = p.packing.friction.value_or(friction.grain);
  t.set("packing_friction_spec", property_spec(friction));
  // The friction property is defined once in setup (the packing value comes in at insert).
  t.add("properties", TemplateContext().set("name", "coefficientFriction").set("spec", property_spec(props["coefficientFriction"])));

  // Walls. Initial targets and gains; granevo updates them as the test runs.
  const double lateral_vmax = 2.0 * p.packing.compaction_strain_rate_per_s * c.apothem_m;
  const double top_vmax = 2.0 * p.packing.compaction_strain_rate_per_s * c.height_m;
  const double side_length = 2.0 * c.apothem_m * std::tan(M_PI / c.plates);
  const double side_area = side_length * c.height_m, top_area = c.plates * std::tan(M_PI / c.plates) * c.apothem_m * c.apothem_m;
  std::string wall_meshes;
  for (int i = 0; i < c.plates; ++i) {
    const Eigen::Vector2d n = plate_normal(i, c.plates);
    const std::string id = "side" + std::to_string(i);
    t.add("sides", TemplateContext()
                       .set("id", id)
                       .set("stl", mesh_dir + "/" + id + ".stl")
                       .set("com_x_m", c.apothem_m * n.x())
                       .set("com_y_m", c.apothem_m * n.y())
                       .set("com_z_m", 0.5 * (c.plate_zlo_m + c.plate_zhi_m))
                       .set("axis_x", -n.x())
                       .set("axis_y", -n.y())
                       .set("target_N", p0 * side_area)
                       .set("vel_max_m_per_s", lateral_vmax)
                       .set("kp", 0.5));
    wall_meshes += id + " ";
  }
  wall_meshes += "top bottom";
  t.set("wall_meshes", wall_meshes).set("n_wall_meshes", c.plates + 2);
  t.set("top_stl", mesh_dir + "/top.stl").set("bottom_stl", mesh_dir + "/bottom.stl");
  t.set("top_com_z_m", c.height_m).set("top_target_N", p0 * top_area).set("top_kp", 0.5);
  t.set("vel_max_m_per_s", top_vmax);

  // Particle templates: insertion radius, full-size mass and inertia, centres about the COM.
  const bool multisphere = !in.particle.is_sphere();
  t.flag("multisphere", multisphere);
  const double to_m = R / in.particle.cluster.sphere_radius;
  const Eigen::Vector3d com = geometry::center_of_mass(in.particle.cluster);
  for (std::size_t k = 0; k < p.particles.size_distribution.size(); ++k) {
    const SizeClass& s = p.particles.size_distribution[k];
    geometry::Cluster full{R * s.scale, {}};
    for (const auto& x : in.particle.cluster.centers) full.centers.push_back((x - com) * to_m * s.scale);
    const geometry::RigidBody body = geometry::rigid_body(full, p.particles.density_kg_per_m3);
    std::vector<double> spheres;
    for (const auto& x : full.centers) spheres.insert(spheres.end(), {x.x(), x.y(), x.z(), f0 * R * s.scale});
    const Eigen::Matrix3d& I = body.inertia;
    t.add("templates", TemplateContext()
                           .set("id", "pts" + std::to_string(k + 1))
                           .set("seed", static_cast<long long>(seeds::next_prime(in.seeds.templates + 1000u * static_cast<std::uint32_t>(k))))
                           .set("nspheres", in.particle.spheres())
                           .set("spheres", vec_text(spheres))
                           .set("mass_kg", body.mass)
                           .set("inertia", vec_text({I(0, 0), I(0, 1), I(0, 2), I(1, 1), I(1, 2), I(2, 2)}))
                           .set("radius_m", f0 * R * s.scale)
                           .set("weight", s.mass_fraction)
                           .set("body_type", static_cast<int>(k + 1)));
  }
  t.set("n_templates", static_cast<int>(p.particles.size_distribution.size()));
  t.set("density_kg_per_m3", p.particles.density_kg_per_m3);
  t.set("seed_distribution", static_cast<long long>(in.seeds.distribution));
  t.set("seed_insert", static_cast<long long>(in.seeds.insertion));
  t.set("particle_count", p.particles.count);
  t.set("insert_radius_m", c.insert_radius_m).set("insert_zlo_m", c.insert_zlo_m).set("insert_zhi_m", c.insert_zhi_m);
  t.set("growth_every", 5);
  t.set("packing_damping_Ns_per_m",
        p.packing.damping_time_s > 0 ? p.sphere_mass_kg() / p.packing.damping_time_s : 0.0);

  // The sample interval depends on the sample's height (the rate rule): granevo sets the
  // variable before the shear stage.
  t.set("sample_steps", "${granevo_sample_steps}");
  t.set("shear_file", in.run_dir + "/shear_samples.txt");
  t.set("dump_file", in.run_dir + "/packing.vtk");
  for (const auto& hook : deck_hooks()) t.set("hook_" + hook, hook_text(p, hook));
  return t;
}

// ---------------------------------------------------------------------------------------------
// Stages

const std::vector<std::string>& deck_stage_names() {
  static const std::vector<std::string> names{"setup", "insert", "grow_begin", "grow_end", "packed", "shear", "finish"};
  return names;
}

const DeckStage* Deck::stage(const std::string& name) const {
  for (const auto& s : stages)
    if (s.name == name) return &s;
  return nullptr;
}

Deck split_deck(const std::string& text) {
  Deck deck;
  deck.text = text;
  std::istringstream in(text);
  std::string line;
  int number = 0;
  DeckStage* current = nullptr;
  while (std::getline(in, line)) {
    ++number;
    const auto b = line.find_first_not_of(" \t");
    if (b != std::string::npos && line.compare(b, 8, "#@stage ") == 0) {
      std::string name = line.substr(b + 8);
      name.erase(name.find_last_not_of(" \t\r") + 1);
      name.erase(0, name.find_first_not_of(" \t"));
      deck.stages.push_back({name, "", number + 1});
      current = &deck.stages.back();
      continue;
    }
    if (current) current->text += line + "\n";
  }
  return deck;
}

std::vector<std::pair<int, std::string>> stage_commands(const DeckStage& stage) {
  std::vector<std::pair<int, std::string>> commands;
  std::istringstream in(stage.text);
  std::string line, pending;
  int number = stage.first_line - 1, start = 0;
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (pending.empty()) start = number;
    // Strip a comment (LIGGGHTS treats '#' outside quotes as a comment).
    if (const auto hash = line.find('#'); hash != std::string::npos) line.erase(hash);
    const auto last = line.find_last_not_of(" \t");
    if (last != std::string::npos && line[last] == '&') {
      pending += line.substr(0, last) + " ";
      continue;
    }
    pending += line;
    if (pending.find_first_not_of(" \t") != std::string::npos) commands.emplace_back(start, pending);
    pending.clear();
  }
  if (pending.find_first_not_of(" \t") != std::string::npos) commands.emplace_back(start, pending);
  return commands;
}

Deck render_triaxial_deck(const std::string& template_text, const std::string& template_name, const DeckInputs& in) {
  const std::string text = render_template(template_text, triaxial_context(in), template_name);
  Deck deck = split_deck(text);
  const auto& names = deck_stage_names();
  std::size_t expected = 0;
  for (const auto& s : deck.stages) {
    const auto it = std::find(names.begin(), names.end(), s.name);
    if (it == names.end())
      throw InputError(template_name + ": unknown stage '#@stage " + s.name + "' (stages: setup, insert, grow_begin, "
                       "grow_end, packed, shear, finish)");
    const std::size_t index = static_cast<std::size_t>(it - names.begin());
    if (index < expected) throw InputError(template_name + ": stage '" + s.name + "' is repeated or out of order");
    expected = index + 1;
  }
  for (const auto& name : names)
    if (!deck.stage(name)) throw InputError(template_name + ": missing '#@stage " + name + "'");
  return deck;
}

}  // namespace granevo::dem
