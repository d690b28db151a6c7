#pragma once
/// The triaxial deck: the sample cell designed from the protocol and the particle, and the
/// rendering of a deck template (liggghts_templates/triaxial.in.template or a user's) into
/// the stages granevo executes. Pure computation: no files, no LIGGGHTS.
///   CellDesign cell = design_cell(protocol, particle);
///   Deck deck = render_triaxial_deck(default_triaxial_template(), "triaxial.in.template",
///                                    {protocol, particle, cell, seeds, "/tmp/run"});
///   for (const auto& stage : deck.stages) ...
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "granevo/dem/particle.hpp"
#include "granevo/dem/protocol.hpp"
#include "granevo/dem/template_text.hpp"

namespace granevo::dem {

/// The regular polygon of lateral plates (apothem = distance of each plate from the axis)
/// and the platens, at insertion, plus the extents the meshes and box must cover.
struct CellDesign {
  int plates = 12;
  double apothem_m = 0.0;            ///< insertion cell
  double height_m = 0.0;             ///< insertion cell (bottom platen at z = 0)
  double final_apothem_m = 0.0;      ///< expected after consolidation (assumed packing fraction)
  double final_height_m = 0.0;
  double insertion_fraction = 0.0;   ///< full-size solid fraction of the insertion cell used
  double plate_half_width_m = 0.0;   ///< half width of a lateral plate (tangential)
  double plate_zlo_m = 0.0, plate_zhi_m = 0.0;
  double platen_half_width_m = 0.0;
  double box_half_width_m = 0.0, box_zlo_m = 0.0, box_zhi_m = 0.0;
  double insert_radius_m = 0.0, insert_zlo_m = 0.0, insert_zhi_m = 0.0;
  double clump_volume_m3 = 0.0;      ///< mean solid volume of one clump (size distribution by mass)
  double clump_mass_kg = 0.0;        ///< mean mass of one clump
  double solid_volume_m3 = 0.0;      ///< all clumps
  double smallest_sphere_radius_m = 0.0;
  double bounding_fraction = 0.0;    ///< insertion-cell fraction of the clumps' bounding spheres at insertion radius
};

/// Sizes the cell: H / D = aspect_ratio at the assumed packing fraction (D = 2 x apothem),
/// inserted at `insertion_fraction` (0: protocol.packing.insertion_packing_fraction, capped
/// so the clumps' bounding spheres at insertion radius fill at most 30 % of the cell).
[[nodiscard]] CellDesign design_cell(const TriaxialProtocol& protocol, const Particle& particle,
                                     double insertion_fraction = 0.0);

/// Outward unit normal of lateral plate i (plate 0 faces +x).
[[nodiscard]] Eigen::Vector2d plate_normal(int i, int plates);

/// Side lengths of the polygon bounded by plates at apothems r (plates in order around the
/// axis): L_i = (r_{i-1} + r_{i+1} - 2 r_i cos(2 pi / n)) / sin(2 pi / n), at least 1 % of
/// the regular polygon's side (a plate pushed out past its neighbours' corner no longer
/// bounds the sample; the floor keeps its servo target positive).
[[nodiscard]] std::vector<double> polygon_sides(const std::vector<double>& apothems);
/// Area of that polygon: sum r_i L_i / 2.
[[nodiscard]] double polygon_area(const std::vector<double>& apothems);

/// The three seeds of one packing attempt (LIGGGHTS wants primes > 10000), derived
/// deterministically from the user's seed and the attempt number.
struct DeckSeeds {
  std::uint32_t templates = 0, distribution = 0, insertion = 0;
};
[[nodiscard]] DeckSeeds derive_seeds(std::uint64_t seed, int attempt);

/// Servo admittances G (m / (N s)), wall velocity = G (F_target - F), from the explicit
/// stability limit of a wall of area A: 2 / (n (k_wall dt + 2 gamma_wall)) x
/// stability_fraction, with n = A / (2 pi R^2) wall contacts of stiffness k_wall and damping
/// gamma_wall (stable up to 1 / stability_fraction times that many contacts).
[[nodiscard]] double servo_admittance(const TriaxialProtocol& protocol, double wall_area_m2);

struct DeckInputs {
  const TriaxialProtocol& protocol;
  const Particle& particle;
  const CellDesign& cell;
  DeckSeeds seeds;
  std::string run_dir;   ///< absolute, no whitespace (LIGGGHTS splits arguments at spaces)
};

/// The mesh files the deck reads, as (file name under run_dir/mesh, STL text).
[[nodiscard]] std::vector<std::pair<std::string, std::string>> cell_meshes(const CellDesign& cell);

/// The values and lists the template's placeholders refer to (see the template's header).
[[nodiscard]] TemplateContext triaxial_context(const DeckInputs& in);

struct DeckStage {
  std::string name;
  std::string text;
  int first_line = 1;   ///< line of the stage's first command in the rendered deck
};

struct Deck {
  std::string text;     ///< the whole rendered deck (saved as RUN_DIR/deck)
  std::vector<DeckStage> stages;
  /// The stage named `name`, or nullptr.
  [[nodiscard]] const DeckStage* stage(const std::string& name) const;
};

/// The stage names a deck must have, in order.
[[nodiscard]] const std::vector<std::string>& deck_stage_names();

/// Renders and splits a template. Throws InputError naming the template and line for an
/// unknown placeholder, and for a missing, repeated or out-of-order "#@stage" marker.
[[nodiscard]] Deck render_triaxial_deck(const std::string& template_text, const std::string& template_name,
                                        const DeckInputs& in);

/// Splits rendered deck text at its "#@stage NAME" lines (no checks on the names).
[[nodiscard]] Deck split_deck(const std::string& text);

/// The commands of a stage: '&' continuation lines joined, comments and blank lines
/// dropped; each with its line number in the rendered deck.
[[nodiscard]] std::vector<std::pair<int, std::string>> stage_commands(const DeckStage& stage);

/// liggghts_templates/triaxial.in.template as built into the library.
[[nodiscard]] const std::string& default_triaxial_template();

}  // namespace granevo::dem
