// The in-process triaxial test: drives a LIGGGHTS instance (through the Engine seam) through
// the stages of the deck: insertion, radius expansion, compaction and consolidation under
// servo control, overlap check, strain-controlled compression, output.
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

#include "granevo/dem/deck.hpp"
#include "granevo/dem/engine.hpp"
#include "granevo/dem/triaxial.hpp"
#include "granevo/error.hpp"
#include "granevo/io/files.hpp"
#include "triaxial_internal.hpp"

namespace granevo::dem::detail {

namespace fs = std::filesystem;

namespace {

double cpu_seconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

double wall_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// A failure of the test itself (not of the input): becomes status "failed".
struct RunFailure {
  std::string message;
};

// A packing that must be thrown away and made again with the next seed.
struct RejectedPacking {
  std::string message;
};

class StageClock {
public:
  StageClock(std::vector<StageCost>& costs, std::string name, const long long& steps)
      : costs_(costs), name_(std::move(name)), steps_(steps), cpu0_(cpu_seconds()), wall0_(wall_seconds()),
        steps0_(steps) {}
  ~StageClock() {
    for (auto& c : costs_)
      if (c.name == name_) {
        add(c);
        return;
      }
    costs_.push_back({name_, 0, 0, 0});
    add(costs_.back());
  }
  StageClock(const StageClock&) = delete;
  StageClock& operator=(const StageClock&) = delete;

private:
  void add(StageCost& c) const {
    c.core_seconds += cpu_seconds() - cpu0_;
    c.wall_seconds += wall_seconds() - wall0_;
    c.steps += steps_ - steps0_;
  }
  std::vector<StageCost>& costs_;
  std::string name_;
  const long long& steps_;
  double cpu0_, wall0_;
  long long steps0_;
};

std::string fmt(double v) { return deck_number(v); }

// Where a branch of the loading path starts: samples after `step` belong to it.
struct PhaseMark {
  long long step = 0;
  int phase = 0;
  int cycle = 0;
};

// One packing attempt and, if it is clean, the compression test on it.
class Test {
public:
  Test(Engine& engine, const Particle& particle, const TriaxialProtocol& protocol, const CellDesign& cell,
       const Deck& deck, const RunOptions& options, TriaxialResult& result, double deadline)
      : e_(engine), particle_(particle), p_(protocol), cell_(cell), deck_(deck), options_(options), result_(result),
        deadline_(deadline), n_(cell.plates), r_(n_), area_(n_), force_(n_) {
    dt_ = p_.timestep();
    p0_ = p_.loading.confining_pressure_Pa;
    total_mass_ = cell_.clump_mass_kg * p_.particles.count;
    lateral_vmax_ = 2.0 * p_.packing.compaction_strain_rate_per_s * cell_.apothem_m;
    top_vmax_ = 2.0 * p_.packing.compaction_strain_rate_per_s * cell_.height_m;
  }

  long long steps() const { return steps_; }

  void setup_and_pack() {
    {
      StageClock clock(result_.stages, "insert", steps_);
      stage("setup");
      stage("insert");
      check_contract();  // after the first run: some computes crash if invoked before one
      steps_ += 1;
      const long long expected = static_cast<long long>(p_.particles.count) * particle_.spheres();
      const long long atoms = e_.atom_count();
      if (atoms != expected)
        throw RejectedPacking{"inserted " + std::to_string(atoms / std::max(1, particle_.spheres())) + " of " +
                              std::to_string(p_.particles.count) + " clumps at insertion packing fraction " +
                              fmt(cell_.insertion_fraction)};
      progress("insert", 0, 1, std::to_string(atoms) + " spheres");
    }
    e_.command("echo none");
    grow();
    // The spheres of a clump touch but do not overlap: the clumps' solid volume is the sum of
    // the sphere volumes (exact for the size classes LIGGGHTS actually drew).
    solid_volume_ = 0.0;
    for (double r : e_.atom_radii()) solid_volume_ += 4.0 / 3.0 * M_PI * r * r * r;
    consolidate();
    check_overlaps();
    e_.command("echo log");
    stage("packed");
    e_.command("echo none");
  }

  void compress() {
    shear();
    e_.command("echo log");
    StageClock clock(result_.stages, "output", steps_);
    stage("finish");
  }

  // loading.stop_after = "packing": the consolidated packing is the result (no shear and
  // finish stages; the deck's finish hook does not run).
  void finish_packing() {
    e_.command("echo log");
    StageClock clock(result_.stages, "output", steps_);
    e_.command("write_dump all custom/vtk " + result_.run_dir + "/packing.vtk id" +
               (particle_.is_sphere() ? "" : " id_multisphere") + " type x y z vx vy vz radius");
  }

  const std::vector<PhaseMark>& phase_marks() const { return phase_marks_; }
  double z0() const { return z0_; }
  double solid_volume_m3() const { return solid_volume_; }
  double h0() const { return h0_; }
  double a0() const { return a0_; }
  int sample_steps() const { return sample_steps_; }

private:
  // ---- deck and contract
  void stage(const std::string& name) {
    const DeckStage* s = deck_.stage(name);
    if (!s) throw RunFailure{"deck has no stage '" + name + "'"};
    for (const auto& [line, command] : stage_commands(*s)) {
      // A deck 'run' inside a stage advances time too.
      std::istringstream in(command);
      std::string word;
      long long n = 0;
      const bool is_run = in >> word && word == "run";
      const double t0 = wall_seconds(), c0 = cpu_seconds();
      e_.command(command);
      if (is_run) {
        result_.run_wall_seconds += wall_seconds() - t0;
        result_.run_core_seconds += cpu_seconds() - c0;
        if (in >> n) steps_ += n;
      }
    }
    // A stage may replace fixes the contact model points to: the next run must re-initialise.
    needs_init_ = true;
  }

  void check_contract() {
    std::vector<std::string> missing;
    for (int i = 0; i < n_; ++i)
      if (!e_.fix_vector("side" + std::to_string(i), 0)) missing.push_back("fix side" + std::to_string(i));
    if (!e_.fix_vector("top", 0)) missing.push_back("fix top");
    if (!e_.fix_vector("bottom", 0)) missing.push_back("fix bottom");
    if (!e_.compute_scalar("ke")) missing.push_back("compute ke");
    if (!e_.variable("granevo_step")) missing.push_back("variable granevo_step");
    if (!missing.empty()) {
      std::string list;
      for (const auto& m : missing) list += (list.empty() ? "" : ", ") + m;
      throw RunFailure{"the deck does not define what granevo drives: " + list};
    }
  }

  void run(long long steps, bool init = false) {
    if (steps <= 0) return;
    if (deadline_ > 0 && wall_seconds() > deadline_) throw RunFailure{"timed out"};
    init = init || needs_init_;
    needs_init_ = false;
    const double t0 = wall_seconds(), c0 = cpu_seconds();
    e_.command("run " + std::to_string(steps) + (init ? " post no" : " pre no post no"));
    result_.run_wall_seconds += wall_seconds() - t0;
    result_.run_core_seconds += cpu_seconds() - c0;
    steps_ += steps;
  }

  void progress(const std::string& stage, double strain, double fraction, const std::string& detail = "") {
    if (options_.on_progress) options_.on_progress({stage, strain, fraction, detail});
  }

  // ---- walls
  void read_walls() {
    for (int i = 0; i < n_; ++i) {
      const std::string id = "side" + std::to_string(i);
      const Eigen::Vector2d n = plate_normal(i, n_);
      r_[i] = *e_.fix_vector(id, 9) * n.x() + *e_.fix_vector(id, 10) * n.y();
      force_[i] = *e_.fix_vector(id, 0) * n.x() + *e_.fix_vector(id, 1) * n.y();
    }
    z_top_ = *e_.fix_vector("top", 11);
    height_ = z_top_;  // the bottom platen stays at z = 0
    f_top_ = *e_.fix_vector("top", 2);
    f_bottom_ = -*e_.fix_vector("bottom", 2);
    const auto sides = polygon_sides(r_);
    section_ = 0;
    for (int i = 0; i < n_; ++i) area_[i] = sides[i] * height_, section_ += 0.5 * r_[i] * sides[i];
  }

  double lateral_stress() const {
    double f = 0, a = 0;
    for (int i = 0; i < n_; ++i) f += force_[i], a += area_[i];
    return f / a;
  }
  double top_stress() const { return f_top_ / section_; }
  double bottom_stress() const { return f_bottom_ / section_; }
  double rms_speed() { return std::sqrt(2.0 * std::max(0.0, *e_.compute_scalar("ke")) / total_mass_); }
  double mean_apothem() const {
    double s = 0;
    for (double r : r_) s += r;
    return s / n_;
  }

  // Stress control: every lateral plate's target is p0 x its current area, the top platen's
  // p0 x the cross-section, each followed with the admittance gain (wall velocity
  // G (F_target - F)).
  void update_servos(bool top) {
    for (int i = 0; i < n_; ++i) {
      const double target = p0_ * area_[i];
      const double kp = servo_gain_scale_ * wall_gain_[i] * servo_admittance(p_, area_[i]) * target / lateral_vmax_;
      const std::string id = "side" + std::to_string(i);
      e_.command("fix_modify " + id + " servo/target_val " + fmt(target));
      e_.command("fix_modify " + id + " servo/ctrlParam " + fmt(kp) + " 0 0");
    }
    if (top) {
      const double target = p0_ * section_;
      const double kp = servo_gain_scale_ * wall_gain_[n_] * servo_admittance(p_, section_) * target / top_vmax_;
      e_.command("fix_modify top servo/target_val " + fmt(target));
      e_.command("fix_modify top servo/ctrlParam " + fmt(kp) + " 0 0");
    }
  }

  // Isotropic compaction: every wall closes in at the same strain rate (velocity = rate x its
  // distance from the axis or the bottom), so the sample keeps its shape and fabric while it
  // jams. The rate is the compaction rate while the mean stress is below 30 % of p0 and falls
  // linearly to zero at p0. Velocity control through the servo: an unreachable force target
  // makes the controller's output kp x vel_max.
  void update_compaction(double mean_stress) {
    const double x = mean_stress / p0_;
    const double rate = p_.packing.compaction_strain_rate_per_s * std::clamp((1.0 - x) / 0.7, 0.0, 1.0);
    for (int i = 0; i < n_; ++i) {
      const std::string id = "side" + std::to_string(i);
      e_.command("fix_modify " + id + " servo/target_val " + fmt(1e6 * p0_ * area_[i]));
      e_.command("fix_modify " + id + " servo/ctrlParam " + fmt(std::max(rate, 1e-9) * r_[i] / lateral_vmax_) + " 0 0");
    }
    e_.command("fix_modify top servo/target_val " + fmt(1e6 * p0_ * section_));
    e_.command("fix_modify top servo/ctrlParam " + fmt(std::max(rate, 1e-9) * height_ / top_vmax_) + " 0 0");
  }

  double mean_stress() const { return (2.0 * lateral_stress() + 0.5 * (top_stress() + bottom_stress())) / 3.0; }

  // ---- packing
  void grow() {
    StageClock clock(result_.stages, "grow", steps_);
    const double f0 = p_.packing.initial_radius_fraction;
    read_walls();
    update_compaction(mean_stress());
    if (f0 >= 1.0) return;
    stage("grow_begin");
    const int every = 5;  // the template's growth_every
    const int update = p_.servo.update_steps;
    const long long total = std::max<long long>(p_.packing.growth_steps, update);
    const int chunks = static_cast<int>((total + update - 1) / update);
    const double r_start = e_.atom_radii().at(0);
    const double skin = p_.numerics.neighbor_skin_fraction * p_.particles.sphere_radius_m;
    double grown_at_init = r_start;
    for (int k = 1; k <= chunks; ++k) {
      const double s_now = f0 * e_.atom_radii().at(0) / r_start;
      const double s_next = f0 + (1.0 - f0) * k / chunks;
      // The neighbour cutoff is fixed at each run's set-up: re-initialise before growth
      // eats into the skin.
      const double r_next = r_start * s_next / f0;
      const bool init = needs_init_ || 2.0 * (r_next - grown_at_init) > 0.25 * skin;
      if (init) grown_at_init = r_next;
      const int applications = update / every + (init ? 1 : 0);
      e_.command("variable growq equal " + fmt(std::pow(s_next / s_now, 1.0 / applications)));
      run(update, init);
      read_walls();
      update_compaction(mean_stress());
      progress("grow", 0, static_cast<double>(k) / chunks, "radius " + fmt(s_next) + " R");
    }
    const double s_now = f0 * e_.atom_radii().at(0) / r_start;
    e_.command("variable growq equal " + fmt(1.0 / s_now));
    e_.command("echo log");
    stage("grow_end");
    e_.command("echo none");
    // Every radius must now be exactly R x its size class's scale.
    const double R = p_.particles.sphere_radius_m;
    for (double r : e_.atom_radii()) {
      bool exact = false;
      for (const auto& c : p_.particles.size_distribution) exact = exact || std::abs(r / (R * c.scale) - 1.0) < 1e-9;
      if (!exact) throw RunFailure{"radius expansion ended at radius " + fmt(r) + " m, not a size class of R = " + fmt(R)};
    }
  }

  void consolidate() {
    StageClock clock(result_.stages, "consolidate", steps_);
    const int update = p_.servo.update_steps;
    const long long max_steps = std::llround(p_.consolidation.max_time_s / dt_);
    long long used = 0;
    int held = 0;
    double lat = 0, top = 0, bottom = 0, speed = 0;
    // Isotropic compaction until the mean stress is near the target, then every wall on its
    // own servo.
    while (used < max_steps) {
      run(update);
      used += update;
      read_walls();
      const double x = mean_stress() / p0_;
      progress("consolidate", 0, std::min(0.99, static_cast<double>(used) / max_steps),
               "compaction: mean stress " + fmt(std::round(mean_stress())) + " Pa, rms speed " + fmt(rms_speed()) + " m/s");
      if (x >= p_.servo.handover_fraction) break;
      update_compaction(mean_stress());
    }
    update_servos(true);
    int disagree = 0, stalled = 0, static_checks = 0;
    double worst_before = 1e300;
    const double tol = p_.consolidation.stress_tolerance;
    // A static sample that has not consolidated after this many servo updates (8000 steps by
    // default, 3-4x what a normal consolidation needs after the handover) is regenerated.
    const int static_limit = std::max(10, static_cast<int>(8000 / update));
    while (true) {
      run(update);
      used += update;
      read_walls();
      lat = lateral_stress() / p0_ - 1.0;
      top = top_stress() / p0_ - 1.0;
      bottom = bottom_stress() / p0_ - 1.0;
      speed = rms_speed();
      const bool ok = at_target_and_still(speed);
      held = ok ? held + 1 : 0;
      // A static sample carries the same axial force at both platens. This LIGGGHTS build
      // occasionally stops counting some contacts in the top servo platen's force (seen after
      // violent compaction); such a packing is regenerated, never measured.
      const bool still = speed < p_.consolidation.speed_tolerance_m_per_s;
      disagree = still && std::abs(lat) < tol && std::abs(top_stress() - bottom_stress()) > 0.05 * p0_ ? disagree + 1 : 0;
      if (disagree >= 5)
        throw RejectedPacking{"platen forces disagree in a static sample (top " + fmt(std::round(top_stress())) +
                              " Pa, bottom " + fmt(std::round(bottom_stress())) + " Pa): LIGGGHTS lost contacts of the top platen"};
      // A wall servo oscillating in place (its force alternating step to step about the
      // target, sampled here at random phase) shows as errors of changing sign in a still
      // sample: halve that wall's gain (to 1/16).
      damp_oscillating_walls(still);
      // A static sample whose wall stresses stop approaching the target will not get there
      // (a wall servo that lost track, seen on very small samples): make a new packing.
      const double worst = std::max({std::abs(lat), std::abs(top), std::abs(bottom)});
      const bool stuck = still && worst > tol && std::abs(worst - worst_before) < 0.1 * tol;
      stalled = stuck ? stalled + 1 : 0;
      worst_before = worst;
      // The admittance assumes the linear contact's stiffness and damping; stiffer contacts
      // (Hertz at high pressure) make the walls chatter in place at that gain. Halve it, up
      // to 1/16, before giving the packing up.
      if (stalled >= 10 && servo_gain_scale_ > 1.0 / 16) {
        servo_gain_scale_ *= 0.5;
        stalled = 0;
        result_.servo_gain_scale = servo_gain_scale_;
      }
      if (stalled >= 20)
        throw RejectedPacking{"consolidation stalled in a static sample " + fmt(worst) +
                              " from the target stress (lateral " + fmt(lat) + ", top " + fmt(top) + ", bottom " +
                              fmt(bottom) + ")"};
      static_checks = still && !ok ? static_checks + 1 : 0;
      update_servos(true);
      if (options_.on_progress) {
        const auto [lo, hi] = plate_range();
        progress("consolidate", 0, std::min(0.99, static_cast<double>(used) / max_steps),
                 "lateral " + fmt(std::round(lateral_stress())) + " Pa (plates " + fmt(std::round(1000 * lo) / 1000) + "-" +
                     fmt(std::round(1000 * hi) / 1000) + " of the target), axial " + fmt(std::round(top_stress())) +
                     " Pa, rms speed " + fmt(speed) + " m/s");
      }
      if (held >= p_.consolidation.hold_checks) break;
      if (static_checks >= static_limit || used >= max_steps) {
        e_.command("write_dump all custom/vtk " + result_.run_dir + "/failed_packing.vtk id type x y z vx vy vz radius");
        const auto [lo, hi] = plate_range();
        const std::string why = static_checks >= static_limit
                                    ? "static for " + std::to_string(static_checks * update) + " steps"
                                    : "within consolidation.max_time_s = " + fmt(p_.consolidation.max_time_s) + " s";
        throw RejectedPacking{"the confining stress was not reached (" + why + "): lateral stress error " + fmt(lat) +
                              " (plates from " + fmt(lo) + " to " + fmt(hi) + " of the target), axial " + fmt(top) +
                              ", bottom " + fmt(bottom) + ", rms speed " + fmt(speed) + " m/s (top platen at z = " +
                              fmt(z_top_) + " m; particles in failed_packing.vtk)"};
      }
    }
    result_.confining_pressure_measured_Pa = lateral_stress();
    result_.axial_stress_consolidated_Pa = 0.5 * (top_stress() + bottom_stress());
    result_.consolidation_stress_error = std::max({std::abs(lat), std::abs(top), std::abs(bottom)});
    for (int i = 0; i < n_; ++i)
      result_.consolidation_stress_error =
          std::max(result_.consolidation_stress_error, std::abs(force_[i] / (p0_ * area_[i]) - 1.0));
    result_.rms_speed_m_per_s = speed;
    result_.kinetic_energy_J = *e_.compute_scalar("ke");
    result_.packing_fraction = solid_volume_ / (section_ * height_);
    result_.sample_height_m = height_;
    result_.sample_diameter_m = 2.0 * mean_apothem();
  }

  // Consolidated, as consolidation and the settle before shear judge it: every wall stress
  // within stress_tolerance of the target and the grains' rms speed below speed_tolerance.
  bool at_target_and_still(double speed) const {
    const double tol = p_.consolidation.stress_tolerance;
    return std::abs(lateral_stress() / p0_ - 1.0) < tol && std::abs(top_stress() / p0_ - 1.0) < tol &&
           std::abs(bottom_stress() / p0_ - 1.0) < tol && speed < p_.consolidation.speed_tolerance_m_per_s;
  }

  // The lowest and highest plate stress / target.
  std::pair<double, double> plate_range() const {
    double lo = 1e300, hi = -1e300;
    for (int i = 0; i < n_; ++i) lo = std::min(lo, force_[i] / area_[i] / p0_), hi = std::max(hi, force_[i] / area_[i] / p0_);
    return {lo, hi};
  }

  void damp_oscillating_walls(bool still) {
    const double tol = p_.consolidation.stress_tolerance;
    for (int i = 0; i <= n_; ++i) {
      const double err = i < n_ ? force_[i] / (p0_ * area_[i]) - 1.0 : top_stress() / p0_ - 1.0;
      auto& signs = error_signs_[i];
      if (!still || std::abs(err) < tol) {
        signs.clear();
        continue;
      }
      signs.push_back(err > 0 ? 1 : -1);
      if (signs.size() > 6) signs.erase(signs.begin());
      int flips = 0;
      for (std::size_t k = 1; k < signs.size(); ++k) flips += signs[k] != signs[k - 1];
      if (signs.size() == 6 && flips >= 3 && wall_gain_[i] > 1.0 / 16) {
        wall_gain_[i] *= 0.5;
        signs.clear();
        result_.oscillating_walls += 1;
      }
    }
  }

  void check_overlaps() {
    const double worst = std::max(0.0, e_.compute_scalar("maxdel").value_or(0.0));
    result_.max_overlap_ratio = worst / cell_.smallest_sphere_radius_m;
    if (result_.max_overlap_ratio > p_.packing.max_overlap_ratio)
      throw RejectedPacking{"grain overlap " + fmt(result_.max_overlap_ratio) + " R after packing exceeds " +
                            fmt(p_.packing.max_overlap_ratio) + " R (interlocked clumps)"};
  }

  // ---- compression
  void set_top_velocity(double v) {
    // Strain control through the servo, changed without a run set-up. With a force target S
    // far beyond reach (1e6 x the confining force) and gain kp <= 1 the controller's output
    // is vel_max x kp x (1 +- F/S): the speed is kp x vel_max to ~1e-6, and a new kp takes
    // effect at the next step. (A new servo/vel_max would take effect only at a set-up, and
    // a set-up in this LIGGGHTS build clears every grain-grain tangential spring: see
    // docs/triaxial.md, "Unload-reload cycles".) Unloading: the target's sign reversed.
    const double speed = std::abs(v);
    if (speed > top_vmax_)
      throw RunFailure{"the platen speed " + fmt(speed) + " m/s exceeds the top servo's vel_max " + fmt(top_vmax_) +
                       " m/s (2 x packing.compaction_strain_rate_per_s x the cell height): lower loading.fast_rate_factor or the rate"};
    const double target = (v >= 0 ? 1e6 : -1e6) * p0_ * a0_;
    e_.command("fix_modify top servo/target_val " + fmt(target));
    e_.command("fix_modify top servo/ctrlParam " + fmt(speed / top_vmax_) + " 0 0");
  }

  double strain() const { return (z0_ - z_top_) / h0_; }

  // Runs `steps` in chunks of the servo update interval at the current top velocity.
  void advance(long long steps) {
    while (steps > 0) {
      const long long n = std::min<long long>(steps, p_.servo.update_steps);
      run(n);
      steps -= n;
      read_walls();
      update_servos(false);
    }
  }

  // Ramps the platen speed linearly from v0 to v1 over `strain_span` of strain (10 steps).
  void ramp(double v0, double v1, double strain_span) {
    const double v_mean = 0.5 * (std::abs(v0) + std::abs(v1));
    const double duration = strain_span * h0_ / std::max(v_mean, 1e-12);
    const long long per = std::max<long long>(1, std::llround(duration / dt_ / 10.0));
    for (int k = 0; k < 10; ++k) {
      set_top_velocity(v0 + (v1 - v0) * (k + 0.5) / 10.0);
      advance(per);
    }
  }

  // After the set-up that the packed and shear stages need (the grains' friction restored,
  // the sample averages defined), which clears the tangential springs: every wall back on its
  // stress servo until the sample holds the confining stress at rest again (as consolidation
  // judges it), so that the compression starts from equilibrium at the grains' friction.
  void settle() {
    StageClock clock(result_.stages, "settle", steps_);
    const int update = p_.servo.update_steps;
    update_servos(true);
    int held = 0, checks = 0;
    for (; checks < 10 * p_.consolidation.hold_checks + 10 && held < p_.consolidation.hold_checks; ++checks) {
      run(update);
      read_walls();
      const bool ok = at_target_and_still(rms_speed());
      held = ok ? held + 1 : 0;
      update_servos(true);
    }
    result_.settle_steps = static_cast<long long>(checks) * update;
  }

  void shear() {
    StageClock clock(result_.stages, "shear", steps_);
    read_walls();
    // The sample interval: sample_strain at the base platen speed (the rate rule).
    const double v_nominal = p_.platen_speed_m_per_s(height_);
    sample_steps_ = static_cast<int>(std::max(1LL, std::llround(p_.loading.sample_strain * height_ / v_nominal / dt_)));
    e_.command("variable granevo_sample_steps equal " + std::to_string(sample_steps_));
    // The shear stage's fixes come in with the one set-up of the compression, then the sample
    // settles; from here on no run is set up again (set_top_velocity).
    e_.command("echo log");
    stage("shear");
    e_.command("echo none");
    settle();
    // Align the time-averaged samples with the start of the compression.
    const long long now = std::llround(*e_.variable("granevo_step"));
    if (now % sample_steps_) {
      run(sample_steps_ - now % sample_steps_);
      read_walls();
    }
    z0_ = z_top_;
    h0_ = height_;
    a0_ = section_;
    start_step_ = std::llround(*e_.variable("granevo_step"));
    phase_marks_ = {{start_step_, static_cast<int>(LoadPhase::Loading), 0}};

    // v: the base platen speed (loading, and every unload-reload cycle); v_load: the loading
    // speed now (fast_rate_factor x v beyond fast_after_strain).
    const double v = p_.platen_speed_m_per_s(h0_);
    result_.platen_speed_m_per_s = v;
    result_.inertial_number = p_.inertial_number(h0_);
    double v_load = v;
    const double fast = p_.loading.fast_rate_factor;
    const double final_strain = p_.loading.final_strain;
    const std::vector<UnloadReloadCycle> cycles = p_.loading.unload_reload.schedule();
    const double ramp_strain = p_.loading.ramp_strain;
    ramp(0.0, v, ramp_strain);
    set_top_velocity(v);
    std::size_t next_cycle = 0;
    const auto mark = [&](LoadPhase phase, int cycle) {
      phase_marks_.push_back({start_step_ + steps_since_start(), static_cast<int>(phase), cycle});
    };
    const auto per_step = [&](double speed) { return speed * dt_ / h0_; };
    // Runs at platen speed `speed` (signed) until the strain reaches `target` (to half a step).
    const auto run_to = [&](double target, double speed) {
      const double direction = speed > 0 ? 1.0 : -1.0;
      while (direction * (target - strain()) > 0.5 * per_step(std::abs(speed))) {
        const long long left = std::llround(direction * (target - strain()) / per_step(std::abs(speed)));
        advance(std::clamp<long long>(left, 1, p_.servo.update_steps));
      }
    };
    while (strain() < final_strain) {
      if (next_cycle < cycles.size()) {
        // The platen slows down over `span` so that it reverses at the cycle's strain.
        const UnloadReloadCycle& ur = cycles[next_cycle];
        const double span = std::min(ramp_strain, 0.25 * ur.amplitude);
        const double slow_down_at = ur.at_strain - span;
        if (strain() + p_.servo.update_steps * per_step(v_load) >= slow_down_at) {
          // Unload by `amplitude` (ramps included), then reload to the reversal strain.
          const int k = static_cast<int>(next_cycle);
          run_to(slow_down_at, v_load);
          ramp(v_load, 0.0, span);
          const double peak = strain();
          mark(LoadPhase::Unloading, k);
          ramp(0.0, -v, span);
          set_top_velocity(-v);
          run_to(peak - ur.amplitude + span, -v);
          ramp(-v, 0.0, span);
          mark(LoadPhase::Reloading, k);
          ramp(0.0, v, span);
          set_top_velocity(v);
          run_to(peak, v);
          mark(LoadPhase::Loading, k + 1);
          if (v_load > v) {
            ramp(v, v_load, ramp_strain);
            set_top_velocity(v_load);
          }
          ++next_cycle;
          continue;
        }
      }
      if (fast > 1.0 && v_load == v && strain() >= p_.loading.fast_after_strain) {
        // Beyond the small-strain window: faster (ramped like the start).
        v_load = fast * v;
        ramp(v, v_load, ramp_strain);
        set_top_velocity(v_load);
        continue;
      }
      advance(p_.servo.update_steps);
      progress("shear", strain(), std::min(1.0, strain() / final_strain));
    }
  }

  long long steps_since_start() { return std::llround(*e_.variable("granevo_step")) - start_step_; }

  Engine& e_;
  const Particle& particle_;
  const TriaxialProtocol& p_;
  const CellDesign& cell_;
  const Deck& deck_;
  const RunOptions& options_;
  TriaxialResult& result_;
  double deadline_;
  int n_;
  std::vector<double> r_, area_, force_;
  bool needs_init_ = true;
  double z_top_ = 0, height_ = 0, f_top_ = 0, f_bottom_ = 0, section_ = 0;
  double dt_ = 0, p0_ = 0, total_mass_ = 0, lateral_vmax_ = 0, top_vmax_ = 0;
  // Multiplies the servo admittance; halved when a static sample stops approaching its target.
  double servo_gain_scale_ = 1.0;
  // Per wall (plates, then the top platen): a further factor, halved for a wall whose force
  // alternates about its target (a servo oscillating in place), and the signs of its last
  // errors.
  std::vector<double> wall_gain_ = std::vector<double>(n_ + 1, 1.0);
  std::vector<std::vector<int>> error_signs_ = std::vector<std::vector<int>>(n_ + 1);
  long long steps_ = 0, start_step_ = 0;
  double z0_ = 0, h0_ = 0, a0_ = 0;
  double solid_volume_ = 0;  // of all clumps, from the grown radii
  int sample_steps_ = 1;
  std::vector<PhaseMark> phase_marks_;
};

// Reads the time-averaged compression samples the deck's fix ave/time wrote.
struct ShearSamples {
  StressStrainCurve curve;
  double mean_kinetic_energy_J = 0.0;
};

ShearSamples read_shear_samples(const fs::path& file, const CellDesign& cell, double solid_volume, double z0, double h0,
                                double a0, double stress0, double lateral0, const std::vector<PhaseMark>& marks) {
  std::ifstream in(file);
  if (!in) throw RunFailure{"the deck wrote no compression samples (" + file.string() + ")"};
  ShearSamples samples;
  StressStrainCurve& c = samples.curve;
  double ke_sum = 0, mismatch = 0, force_sum = 0;
  auto push = [&](double eps, double sa, double sl, double ev, double phi, const PhaseMark& m) {
    c.axial_strain.push_back(eps), c.axial_stress_Pa.push_back(sa), c.lateral_stress_Pa.push_back(sl);
    c.volumetric_strain.push_back(ev), c.packing_fraction.push_back(phi), c.phase.push_back(m.phase);
    c.cycle.push_back(m.cycle);
  };
  push(0.0, stress0, lateral0, 0.0, solid_volume / (a0 * h0), marks.front());
  const int n = cell.plates;
  std::string line;
  std::vector<double> r(n);
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream row(line);
    long long step = 0;
    double ftop = 0, fbottom = 0, ztop = 0;
    row >> step >> ftop >> fbottom >> ztop;
    // Samples of the settle before the compression (the averages start with the shear stage).
    if (row && step <= marks.front().step) continue;
    double lateral_force = 0;
    bool good = static_cast<bool>(row);
    for (int i = 0; i < n && good; ++i) {
      double fx, fy, x, y;
      row >> fx >> fy >> x >> y;
      good = static_cast<bool>(row);
      const Eigen::Vector2d nn = plate_normal(i, n);
      r[i] = x * nn.x() + y * nn.y();
      lateral_force += fx * nn.x() + fy * nn.y();
    }
    double ke = 0;
    row >> ke;
    good = good && static_cast<bool>(row);
    if (!good) throw RunFailure{"cannot read the compression sample line '" + line + "' in " + file.string()};
    ke_sum += ke;
    mismatch += std::abs(ftop + fbottom);
    force_sum += 0.5 * (std::abs(ftop) + std::abs(fbottom));
    const double height = ztop;
    const auto sides = polygon_sides(r);
    double section = 0, lateral_area = 0;
    for (int i = 0; i < n; ++i) section += 0.5 * r[i] * sides[i], lateral_area += sides[i] * height;
    // The branch of a sample is the last one that started before the end of its interval.
    const PhaseMark* m = &marks.front();
    for (const auto& mk : marks)
      if (step > mk.step) m = &mk;
    const double volume = section * height;
    push((z0 - ztop) / h0, 0.5 * (ftop - fbottom) / a0, lateral_force / lateral_area, 1.0 - volume / (a0 * h0),
         solid_volume / volume, *m);
  }
  if (c.size() < 3) throw RunFailure{"too few compression samples in " + file.string()};
  // Quasi-static compression: both platens carry the same force (to the stress waves).
  if (mismatch > 0.1 * force_sum)
    throw RunFailure{"the platen forces disagree by " + fmt(mismatch / force_sum) +
                     " on average during the compression (LIGGGHTS lost contacts of a platen)"};
  samples.mean_kinetic_energy_J = ke_sum / static_cast<double>(c.size() - 1);
  return samples;
}

}  // namespace

TriaxialResult run_in_process(const Particle& particle, const TriaxialProtocol& protocol, std::uint64_t seed,
                              const RunOptions& options) {
  check_triaxial_input(particle, protocol);
  const double cpu0 = cpu_seconds(), wall0 = wall_seconds();
  TriaxialResult result;
  result.seed = seed;
  result.clumps = protocol.particles.count;
  result.spheres = protocol.particles.count * particle.spheres();
  result.timestep_s = protocol.timestep();
  result.inertial_number = protocol.inertial_number();
  result.estimator = to_string(protocol.analysis.estimator);
  fs::create_directories(options.run_dir);
  const fs::path run_dir = fs::absolute(options.run_dir).lexically_normal();
  result.run_dir = run_dir.string();
  result.log_path = (run_dir / "log").string();
  const auto [template_text, template_name] = load_template(protocol);
  const double deadline = options.timeout_s > 0 ? wall0 + options.timeout_s : 0.0;

  double insertion_fraction = 0.0;
  // A retry after interlocking grows the clumps from a larger radius (a ring of n touching
  // spheres lets a sphere of radius f R through its hole only below f = 1 / (2 sin(pi / n))).
  TriaxialProtocol attempt_protocol = protocol;
  try {
    for (int attempt = 0;; ++attempt) {
      result.packing_attempts = attempt + 1;
      const CellDesign cell = design_cell(attempt_protocol, particle, insertion_fraction);
      const Deck deck = render_triaxial_deck(template_text, template_name,
                                             {attempt_protocol, particle, cell, derive_seeds(seed, attempt), run_dir.string()});
      io::write_text(run_dir / "deck", deck.text);
      for (const auto& [name, stl] : cell_meshes(cell)) io::write_text(run_dir / "mesh" / name, stl);
      fs::remove(run_dir / "shear_samples.txt");
      const fs::path log = run_dir / "log";
      if (attempt > 0 && fs::exists(log)) fs::rename(log, run_dir / ("log.attempt" + std::to_string(attempt)));
      auto engine = open_liggghts({log, options.communicator});
      Test test(*engine, particle, attempt_protocol, cell, deck, options, result, deadline);
      try {
        test.setup_and_pack();
      } catch (const RejectedPacking& r) {
        result.steps += test.steps();
        result.rejected_packings.push_back("attempt " + std::to_string(attempt + 1) + ": " + r.message);
        if (attempt + 1 >= protocol.packing.max_attempts)
          throw RunFailure{"no clean packing in " + std::to_string(attempt + 1) + " attempts; last: " + r.message};
        if (r.message.rfind("inserted", 0) == 0) {
          insertion_fraction = 0.75 * cell.insertion_fraction;  // a larger cell for the next try
        } else if (r.message.find("interlocked") != std::string::npos) {
          auto& f0 = attempt_protocol.packing.initial_radius_fraction;
          f0 += 0.5 * (1.0 - f0);
          result.rejected_packings.back() += "; next attempt grows from " + fmt(f0) + " R";
        }
        continue;
      }
      if (protocol.loading.packing_only()) {
        test.finish_packing();
        result.steps += test.steps();
        break;
      }
      test.compress();
      result.steps += test.steps();
      engine.reset();
      const double stress0 = result.axial_stress_consolidated_Pa;
      ShearSamples samples = read_shear_samples(run_dir / "shear_samples.txt", cell, test.solid_volume_m3(), test.z0(), test.h0(),
                                                test.a0(), stress0, result.confining_pressure_measured_Pa,
                                                test.phase_marks());
      result.curve = std::move(samples.curve);
      result.mean_shear_kinetic_energy_J = samples.mean_kinetic_energy_J;
      break;
    }
    if (protocol.loading.packing_only()) {
      // No curve: every curve figure is undefined (null in result.json).
      constexpr double none = std::numeric_limits<double>::quiet_NaN();
      result.figures = {none, none, none, none, none, none, none};
      result.status = "ok";
      result.message = "packing only (loading.stop_after = packing): no compression";
    } else {
      result.moduli = analyse_moduli(result.curve, protocol.analysis);
      result.figures = curve_figures(result.curve, protocol.loading.confining_pressure_Pa);
      result.youngs_modulus_Pa = modulus_of(result.moduli, protocol.analysis.estimator, protocol.analysis);
      result.secant_0_25_Pa = secant_modulus(result.curve, 0.0025);
      result.secant_0_5_Pa = secant_modulus(result.curve, 0.005);
      if (std::isfinite(result.youngs_modulus_Pa)) result.status = "ok";
      else result.message = "the " + result.estimator + " modulus could not be computed from the curve";
    }
  } catch (const RunFailure& f) {
    result.status = "failed";
    result.message = f.message;
  }
  result.core_seconds = cpu_seconds() - cpu0;
  result.wall_seconds = wall_seconds() - wall0;
  write_outputs(result, run_dir);
  return result;
}

}  // namespace granevo::dem::detail
