#pragma once
/// Sample preparation as part of the model: the simulated packings are prepared to a target
/// initial packing fraction phi (solid volume / sample volume at the start of shear) by the
/// packing-stage grain friction mu_p (0 packs densest, the grains' friction loosest). phi(mu_p)
/// falls monotonically; PackingFrictionSearch finds mu_p for a target by bracketing and
/// interpolation on packing-only probes, ask/tell, so any engine (or a test double) can run
/// the probes, many experiments at once. Everything it learns about phi(mu_p) for one
/// (packing protocol, particle) is a PackingCurve, kept in a PreparationCache (in memory and on
/// disk) and reused by later targets, seeds and candidate models.
///   PackingFrictionSearch s(0.492, 0.1, {0.0, 0.25}, options, cache.find(key));
///   while (auto mu = s.next()) s.tell(probe(*mu));  // probe: packing fraction per probe seed
///   PreparationResult r = s.result();                // r.status, r.friction, r.packing_fraction
/// The method, its measured accuracy and its limits: docs/calibration.md, "Sample preparation".
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "granevo/calibration/dataset.hpp"
#include "granevo/calibration/effect.hpp"

namespace granevo::calibration {

/// One packing-only probe: the packing friction tried and the packing fraction reached with
/// each probe seed (NaN where that packing failed).
struct PackingProbe {
  double friction = 0.0;
  std::vector<double> packing_fractions;
  double core_seconds = 0.0;
  /// Mean over the finite values; NaN if none.
  [[nodiscard]] double mean() const;
  [[nodiscard]] int n_ok() const;
};

/// What is known about phi(mu_p) for one packing protocol and particle: probes sorted by
/// friction (a probe at a friction already probed replaces it).
struct PackingCurve {
  std::vector<PackingProbe> probes;
  void add(const PackingProbe& probe);
  [[nodiscard]] const PackingProbe* at(double friction) const;  ///< the probe at exactly this friction
  /// Local slope dphi/dmu_p near `friction` from the two successful probes nearest to it;
  /// nullopt with fewer than two at distinct frictions.
  [[nodiscard]] std::optional<double> slope_near(double friction) const;
};

/// How the search works (the defaults are what docs/calibration.md measured).
struct PreparationOptions {
  /// A probe whose mean packing fraction is within this of the target, and whose standard
  /// error is within it too, ends the search.
  double tolerance = 0.002;
  /// Engine probes (each on every probe seed) per search from scratch.
  int max_probes = 6;
  /// Probes for a model whose base model's preparation is known (a candidate effect): one
  /// probe at the base model's friction; where it disagrees with the target beyond its noise,
  /// one secant step with the base curve's slope, not probed (status "predicted").
  int max_derived_probes = 1;
  /// Probe seeds (user seeds: mixed with the experiment id like the runs' seeds, so the
  /// probes' packings are those of the runs with seeds 1 and 2).
  std::vector<std::uint64_t> probe_seeds = {1, 2};
  /// Slope dphi/dmu_p used for the first step when no probe pair gives one (measured on
  /// triangle trimers, docs/calibration.md).
  double default_slope = -0.3;
  /// A bracket narrower than this in friction ends the search at its better end.
  double min_friction_step = 0.004;
  /// The smallest seed-to-seed standard deviation of phi per packing that a search believes
  /// when it ends at a single probe: the probes' own scatter, from a few degrees of freedom,
  /// is sometimes small by chance (two seeds that agree), and a probe of two packings then
  /// looks exact. Measured: 0.0031 at 300 triangle trimers, 0.005 at 64 (docs/calibration.md);
  /// with the default 2 probe seeds a probe alone can then not end the search (its standard
  /// error 0.0021 exceeds the tolerance) and the answer is the line through the probes. 0 trusts
  /// the probes' scatter alone (a large sample whose phi scatters less).
  double seed_sd_floor = 0.003;
  void validate(const std::string& where = "preparation") const;
};

/// Outcome of one search.
struct PreparationResult {
  /// "matched": phi at `friction` is known within the tolerance (a probe within tolerance
  /// whose seed noise is within it too, or the root of a line through the probes around the
  /// target with a standard error within it); "nearest": the root of that line, known less
  /// precisely (the budget ran out or the probes are noisier than the tolerance);
  /// "predicted": a secant step from the nearest probe, not probed (derived searches, or the
  /// budget ran out before the target was bracketed); "unreachable": the target lies
  /// outside the range the friction bounds reach (message names it); "failed": the probes
  /// failed (message says why).
  std::string status = "failed";
  std::string message;
  double target = 0.0;
  double tolerance = 0.0;
  double friction = 0.0;                         ///< packing friction to run with
  /// The expected phi at `friction` (a probe's mean, or the target for a line's root or a
  /// secant step) and its standard error where known.
  std::optional<double> packing_fraction;
  std::optional<double> packing_fraction_se;
  double min_friction = 0.0, max_friction = 0.0; ///< the bounds searched
  std::optional<double> densest, loosest;        ///< phi at the bounds, where probed
  int new_probes = 0;                            ///< probes run by this search (not from the cache)
  double core_seconds = 0.0;                     ///< of those probes
  PackingCurve curve;                            ///< every probe known at the end
  [[nodiscard]] bool usable() const { return status == "matched" || status == "nearest" || status == "predicted"; }
};

/// Ask/tell search for the packing friction that gives `target` (phi decreasing with mu_p):
/// accepts a known probe within tolerance (and with seed noise within it) at once; otherwise
/// probes the start friction, steps towards the target with the known (or default) slope
/// until the target is bracketed, then probes the root of a least-squares line through the
/// (at most 4) probes nearest to it, every packing one point, until the root is where a probe
/// already is or the budget is spent. Refuses (status "unreachable") when a bound's probe is
/// still on the wrong side of the target by more than the tolerance and twice its noise,
/// after probing the other bound so that the message names the whole reachable range.
class PackingFrictionSearch {
public:
  /// `known` (may be null): the cached curve of this packing protocol. `hint_slope`: a slope
  /// from a related curve (the base model's) for the first step. `max_probes` overrides the
  /// options' (e.g. max_derived_probes).
  PackingFrictionSearch(double target, double start_friction, double min_friction, double max_friction,
                        PreparationOptions options, const PackingCurve* known = nullptr,
                        std::optional<double> hint_slope = std::nullopt, std::optional<int> max_probes = std::nullopt);
  /// The next friction to probe; nullopt once done.
  [[nodiscard]] std::optional<double> next() const { return next_; }
  /// The probe of the friction next() asked for (its friction must match).
  void tell(const PackingProbe& probe);
  [[nodiscard]] bool done() const { return !next_; }
  [[nodiscard]] const PreparationResult& result() const { return result_; }

private:
  void decide();
  void finish(const std::string& status, std::optional<double> friction, std::optional<double> phi,
              std::optional<double> se, std::string message = {});
  double target_, min_, max_;
  PreparationOptions options_;
  std::optional<double> hint_slope_;
  int max_probes_;
  PackingCurve curve_;
  std::optional<double> next_;
  PreparationResult result_;
};

/// Runs a whole search with a probe function (synchronous; tests and simple callers).
[[nodiscard]] PreparationResult find_packing_friction(double target, double start_friction, double min_friction,
                                                      double max_friction, const PreparationOptions& options,
                                                      const std::function<PackingProbe(double friction)>& probe,
                                                      const PackingCurve* known = nullptr);

/// The packing curves learnt so far, by packing key; thread-safe. With a file, every curve
/// is loaded at construction (a corrupt or foreign file is ignored with a warning in
/// warning()) and save() writes all of them atomically, so a repeated or resumed run in the
/// same output folder starts from them.
class PreparationCache {
public:
  explicit PreparationCache(std::filesystem::path file = {});
  [[nodiscard]] std::optional<PackingCurve> find(const std::string& key) const;
  /// Merges the curve's probes into the key's curve and saves (when there is a file).
  void store(const std::string& key, const PackingCurve& curve, const nlohmann::json& description = nullptr);
  /// The result of a search by its match key (packing key + target + tolerance + bounds), so
  /// that a repeated run answers it without searching again (the curve is not stored twice).
  void store_result(const std::string& match_key, const PreparationResult& result);
  [[nodiscard]] std::optional<PreparationResult> find_result(const std::string& match_key) const;
  [[nodiscard]] const std::string& warning() const { return warning_; }
  [[nodiscard]] const std::filesystem::path& file() const { return file_; }
  [[nodiscard]] std::size_t size() const;
  void save() const;

private:
  std::filesystem::path file_;
  mutable std::mutex mutex_;
  std::map<std::string, PackingCurve> curves_;
  std::map<std::string, nlohmann::json> descriptions_;
  std::map<std::string, nlohmann::json> results_;
  std::string warning_;
};

/// What a model asks of the sample preparation (the model JSON's "preparation" object):
///   {"target_packing_fraction": "measured" | NUMBER | "none", "tolerance": 0.002,
///    "max_probes": 6, "max_derived_probes": 2, "probe_seeds": [1, 2],
///    "min_packing_friction": 0, "max_packing_friction": (the grains' contact.friction)}
/// "measured" (also the default when the object is given without the key) takes each
/// experiment's initial_packing_fraction from the dataset and leaves experiments without one
/// at the protocol's packing friction; a number applies to every experiment; "none" (or no
/// preparation object) keeps protocol.packing.friction as it is (a fixed preparation).
struct PreparationSpec {
  enum class Target { None, Measured, Value };
  Target target = Target::None;
  double value = 0.0;  ///< for Target::Value
  PreparationOptions options;
  std::optional<double> min_friction;
  std::optional<double> max_friction;  ///< unset: the grains' friction (contact.friction)
  [[nodiscard]] bool matches() const { return target != Target::None; }
  /// The target for one experiment, if any.
  [[nodiscard]] std::optional<double> target_for(const Experiment& experiment) const;
};
/// Parses model.preparation (null or {} = none); errors name `where`.key.
[[nodiscard]] PreparationSpec preparation_spec(const nlohmann::json& preparation, const std::string& where = "model.preparation");
[[nodiscard]] nlohmann::json to_json(const PreparationSpec& spec);
/// The model with preparation {"target_packing_fraction": "measured"} (or a number).
[[nodiscard]] ModelSpec with_matched_preparation(const ModelSpec& model, std::optional<double> value = std::nullopt);

/// The part of a complete protocol (TriaxialProtocol::to_json) that decides the packing at
/// the start of shear: everything except packing.friction (the search's variable), the
/// compression (loading.* but the confining pressure), the analysis, the shear-only grain
/// friction contact.friction, and deck fragments at the hooks after_packing, before_shear
/// and finish. Two protocols with the same packing_protocol give the same packing for the
/// same seed and packing friction.
[[nodiscard]] nlohmann::json packing_protocol(const nlohmann::json& protocol);

/// What the simulator did to prepare one experiment's packings (reported per experiment).
struct PreparationOutcome {
  std::string method = "fixed";  ///< "fixed" (the protocol's packing friction) or "matched"
  double packing_friction = 0.0;
  std::optional<double> target;   ///< matched only
  PreparationResult search;       ///< matched only
  bool from_base_model = false;   ///< the search started from the base model's friction
  bool reused = false;            ///< found by an earlier call: no probe run for it this time
  [[nodiscard]] bool usable() const { return method == "fixed" || search.usable(); }
};

[[nodiscard]] nlohmann::json to_json(const PackingCurve& curve);
[[nodiscard]] PackingCurve packing_curve_from_json(const nlohmann::json& j, const std::string& where = "curve");
[[nodiscard]] nlohmann::json to_json(const PreparationResult& result);
/// Reads to_json(PreparationResult) back (the curve if present).
[[nodiscard]] PreparationResult preparation_result_from_json(const nlohmann::json& j, const std::string& where = "result");
[[nodiscard]] nlohmann::json to_json(const PreparationOutcome& outcome);

/// "triangle trimers", "straight trimers", "dimers", "spheres", "4-sphere clumps", ... for
/// messages.
[[nodiscard]] std::string shape_words(const geometry::Cluster& cluster);

}  // namespace granevo::calibration
