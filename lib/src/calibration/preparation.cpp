#include "granevo/calibration/preparation.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "granevo/error.hpp"
#include "granevo/geometry/descriptors.hpp"
#include "granevo/io/files.hpp"
#include "granevo/io/json_reader.hpp"

namespace granevo::calibration {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string num(double v, int digits = 4) {
  if (!std::isfinite(v)) return "-";
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*g", digits, v);
  return buf;
}

bool same_friction(double a, double b) { return std::fabs(a - b) <= 1e-9 * std::max(1.0, std::fabs(a) + std::fabs(b)); }

}  // namespace

// ------------------------------------------------------------------------------------------
// Probes and curves

double PackingProbe::mean() const {
  double s = 0.0;
  int n = 0;
  for (double v : packing_fractions)
    if (std::isfinite(v)) s += v, ++n;
  return n ? s / n : kNaN;
}

int PackingProbe::n_ok() const {
  return static_cast<int>(std::count_if(packing_fractions.begin(), packing_fractions.end(), [](double v) { return std::isfinite(v); }));
}

void PackingCurve::add(const PackingProbe& probe) {
  for (auto& p : probes)
    if (same_friction(p.friction, probe.friction)) {
      p = probe;
      return;
    }
  probes.push_back(probe);
  std::sort(probes.begin(), probes.end(), [](const PackingProbe& a, const PackingProbe& b) { return a.friction < b.friction; });
}

const PackingProbe* PackingCurve::at(double friction) const {
  for (const auto& p : probes)
    if (same_friction(p.friction, friction)) return &p;
  return nullptr;
}

std::optional<double> PackingCurve::slope_near(double friction) const {
  std::vector<const PackingProbe*> ok;
  for (const auto& p : probes)
    if (p.n_ok() > 0) ok.push_back(&p);
  if (ok.size() < 2) return std::nullopt;
  std::sort(ok.begin(), ok.end(), [&](const PackingProbe* a, const PackingProbe* b) {
    return std::fabs(a->friction - friction) < std::fabs(b->friction - friction);
  });
  const double df = ok[1]->friction - ok[0]->friction;
  if (std::fabs(df) < 1e-12) return std::nullopt;
  return (ok[1]->mean() - ok[0]->mean()) / df;
}

void PreparationOptions::validate(const std::string& where) const {
  if (!(tolerance > 0.0 && tolerance < 0.05))
    throw InputError(where + ".tolerance", "must be in (0, 0.05) (packing fraction)", to_message(tolerance));
  if (max_probes < 1 || max_probes > 30) throw InputError(where + ".max_probes", "must be in [1, 30]", std::to_string(max_probes));
  if (max_derived_probes < 1 || max_derived_probes > 30)
    throw InputError(where + ".max_derived_probes", "must be in [1, 30]", std::to_string(max_derived_probes));
  if (probe_seeds.empty() || probe_seeds.size() > 16)
    throw InputError(where + ".probe_seeds", "must hold 1 to 16 seeds", std::to_string(probe_seeds.size()));
  if (!(default_slope < 0.0)) throw InputError(where + ".default_slope", "must be < 0 (phi falls with friction)", to_message(default_slope));
  if (!(min_friction_step > 0.0)) throw InputError(where + ".min_friction_step", "must be > 0", to_message(min_friction_step));
  if (!(seed_sd_floor >= 0.0 && seed_sd_floor < 0.05))
    throw InputError(where + ".seed_sd_floor", "must be in [0, 0.05) (packing fraction)", to_message(seed_sd_floor));
}

// ------------------------------------------------------------------------------------------
// The search

PackingFrictionSearch::PackingFrictionSearch(double target, double start_friction, double min_friction, double max_friction,
                                             PreparationOptions options, const PackingCurve* known,
                                             std::optional<double> hint_slope, std::optional<int> max_probes)
    : target_(target), min_(min_friction), max_(max_friction), options_(std::move(options)), hint_slope_(hint_slope),
      max_probes_(max_probes.value_or(options_.max_probes)) {
  options_.validate();
  if (!(target > 0.0 && target < 1.0)) throw InputError("preparation target", "must be a packing fraction in (0, 1)", to_message(target));
  if (!(min_friction >= 0.0 && max_friction > min_friction && std::isfinite(max_friction)))
    throw InputError("preparation friction bounds", "must satisfy 0 <= min < max",
                     to_message(min_friction) + ", " + to_message(max_friction));
  if (known) curve_ = *known;
  result_.target = target;
  result_.tolerance = options_.tolerance;
  result_.min_friction = min_;
  result_.max_friction = max_;
  next_ = std::clamp(start_friction, min_, max_);
  decide();
}

void PackingFrictionSearch::tell(const PackingProbe& probe) {
  if (!next_) throw InputError("PackingFrictionSearch::tell", "the search is done", to_message(probe.friction));
  if (!same_friction(probe.friction, *next_))
    throw InputError("PackingFrictionSearch::tell", "must answer the friction asked (" + to_message(*next_) + ")",
                     to_message(probe.friction));
  curve_.add(probe);
  ++result_.new_probes;
  result_.core_seconds += probe.core_seconds;
  if (probe.n_ok() == 0) {
    finish("failed", std::nullopt, std::nullopt, std::nullopt,
           "every packing probe at packing friction " + num(probe.friction) + " failed");
    return;
  }
  decide();
}

void PackingFrictionSearch::finish(const std::string& status, std::optional<double> friction, std::optional<double> phi,
                                   std::optional<double> se, std::string message) {
  next_.reset();
  result_.status = status;
  result_.message = std::move(message);
  if (friction) result_.friction = *friction;
  result_.packing_fraction = phi;
  result_.packing_fraction_se = se;
  if (const auto* p = curve_.at(min_); p && p->n_ok()) result_.densest = p->mean();
  if (const auto* p = curve_.at(max_); p && p->n_ok()) result_.loosest = p->mean();
  result_.curve = curve_;
}

namespace {

// The probes' seed-to-seed standard deviation of phi, pooled over probes with >= 2 packings.
std::optional<double> pooled_seed_sd(const std::vector<const PackingProbe*>& ok) {
  double ss = 0.0, dof = 0.0;
  for (const auto* p : ok) {
    if (p->n_ok() < 2) continue;
    const double m = p->mean();
    for (double v : p->packing_fractions)
      if (std::isfinite(v)) ss += (v - m) * (v - m);
    dof += p->n_ok() - 1;
  }
  if (!(dof > 0.0)) return std::nullopt;
  return std::sqrt(ss / dof);
}

// A straight line through the probes' packings (every seed one point): its root for the
// target and the standard error of the line at the root.
struct LineRoot {
  double root = 0.0, slope = 0.0, se = 0.0;
  bool ok = false;
};

LineRoot line_root(const std::vector<const PackingProbe*>& probes, double target, std::optional<double> seed_sd) {
  LineRoot r;
  double n = 0.0, sx = 0.0, sy = 0.0;
  for (const auto* p : probes)
    for (double v : p->packing_fractions)
      if (std::isfinite(v)) n += 1.0, sx += p->friction, sy += v;
  if (n < 2.0) return r;
  const double mx = sx / n, my = sy / n;
  double sxx = 0.0, sxy = 0.0;
  for (const auto* p : probes)
    for (double v : p->packing_fractions)
      if (std::isfinite(v)) sxx += (p->friction - mx) * (p->friction - mx), sxy += (p->friction - mx) * (v - my);
  if (!(sxx > 0.0)) return r;
  r.slope = sxy / sxx;
  if (!(r.slope < 0.0)) return r;
  r.root = mx + (target - my) / r.slope;
  double ssr = 0.0;
  for (const auto* p : probes)
    for (double v : p->packing_fractions)
      if (std::isfinite(v)) ssr += std::pow(v - (my + r.slope * (p->friction - mx)), 2);
  // The scatter about the line (curvature included) when it has degrees of freedom, else the
  // seeds' own scatter.
  const double s = n > 2.0 ? std::sqrt(ssr / (n - 2.0)) : seed_sd.value_or(0.0);
  r.se = s * std::sqrt(1.0 / n + (r.root - mx) * (r.root - mx) / sxx);
  r.ok = true;
  return r;
}

}  // namespace

void PackingFrictionSearch::decide() {
  const double t = target_, tol = options_.tolerance;
  std::vector<const PackingProbe*> ok;
  for (const auto& p : curve_.probes)
    if (p.n_ok() > 0 && p.friction >= min_ - 1e-12 && p.friction <= max_ + 1e-12) ok.push_back(&p);
  const std::optional<double> seed_sd = pooled_seed_sd(ok);
  // Standard error of one probe's mean (0 when the seeds' scatter is unknown: one seed each).
  auto se = [&](const PackingProbe* p) { return seed_sd ? *seed_sd / std::sqrt(static_cast<double>(p->n_ok())) : 0.0; };
  auto closest = [&]() -> const PackingProbe* {
    const PackingProbe* best = nullptr;
    for (const auto* p : ok)
      if (!best || std::fabs(p->mean() - t) < std::fabs(best->mean() - t)) best = p;
    return best;
  };
  auto at_probe = [&](const std::string& status, const PackingProbe* p, const std::string& message = {}) {
    finish(status, p->friction, p->mean(), se(p), message);
  };
  // 1. A known probe within tolerance whose own noise is within tolerance too, the seeds'
  // scatter taken no smaller than the floor: two seeds that agree by chance do not make a
  // probe exact (issue 13: such a stop left tri_p170k 0.0057 from its target on fresh seeds).
  auto se_floored = [&](const PackingProbe* p) {
    return std::max(se(p), options_.seed_sd_floor / std::sqrt(static_cast<double>(p->n_ok())));
  };
  if (const auto* c = closest(); c && std::fabs(c->mean() - t) <= tol && se_floored(c) <= tol) {
    at_probe("matched", c);
    return;
  }
  if (ok.empty()) {
    if (result_.new_probes >= max_probes_) {
      finish("failed", std::nullopt, std::nullopt, std::nullopt, "no packing probe succeeded");
      return;
    }
    next_ = std::clamp(next_.value_or(min_), min_, max_);
    return;
  }
  // A derived search (one probe allowed) keeps its start friction when the probe agrees with
  // the target within its noise: a correction from a single noisy probe would add noise.
  if (max_probes_ == 1 && ok.size() == 1) {
    const PackingProbe* p = ok.front();
    if (std::fabs(p->mean() - t) <= std::max(tol, 2.0 * se(p))) {
      at_probe("matched", p, "the probe at the start friction agrees with the target within its noise");
      return;
    }
  }
  // 2. Which side each probe is on (phi falls with friction).
  const PackingProbe *dense = nullptr, *loose = nullptr;
  for (const auto* p : ok) {
    if (p->mean() > t && (!dense || p->friction > dense->friction)) dense = p;
    if (p->mean() < t && (!loose || p->friction < loose->friction)) loose = p;
  }
  const bool budget_left = result_.new_probes < max_probes_;
  auto unreachable = [&](bool too_dense_target) {
    // Name the whole range: probe the other bound first if it is not known.
    const double other = too_dense_target ? max_ : min_;
    if (!curve_.at(other)) {
      next_ = other;
      return;
    }
    std::string range;
    const auto* lo = curve_.at(min_);
    const auto* hi = curve_.at(max_);
    if (lo && lo->n_ok()) range += "packing friction " + num(min_) + " packs at " + num(lo->mean()) + " (the densest)";
    if (hi && hi->n_ok())
      range += std::string(range.empty() ? "" : ", ") + "packing friction " + num(max_) + " at " + num(hi->mean()) + " (the loosest)";
    if (lo && hi && lo->n_ok() && hi->n_ok())
      range += "; reachable " + num(hi->mean()) + " to " + num(lo->mean()) + " (+- " + num(tol) + ")";
    const PackingProbe* c = closest();
    finish("unreachable", c->friction, c->mean(), se(c),
           "the target initial packing fraction " + num(t) + " cannot be reached by the packing-stage friction (" + range +
               (too_dense_target ? "): the target is denser than friction " + num(min_) + " packs"
                                 : "): the target is looser than friction " + num(max_) +
                                       " packs (model.preparation.max_packing_friction widens the range)"));
  };
  if (dense && loose) {
    // 3. Bracketed: a line through the probes nearest the interpolated root (at most 4).
    double guess = 0.5 * (dense->friction + loose->friction);
    if (dense->friction < loose->friction)
      guess = dense->friction + (t - dense->mean()) * (loose->friction - dense->friction) / (loose->mean() - dense->mean());
    std::vector<const PackingProbe*> near = ok;
    std::sort(near.begin(), near.end(), [&](const PackingProbe* a, const PackingProbe* b) {
      return std::fabs(a->friction - guess) < std::fabs(b->friction - guess);
    });
    if (near.size() > 4) near.resize(4);
    LineRoot line = line_root(near, t, seed_sd);
    if (!line.ok) line = line_root(ok, t, seed_sd);  // noise tilted the local line: use all probes
    double root = line.ok ? line.root : guess;
    root = std::clamp(root, min_, max_);
    const double line_se = line.ok ? line.se : 0.0;
    const PackingProbe* nearest = near.front();
    for (const auto* p : ok)
      if (std::fabs(p->friction - root) < std::fabs(nearest->friction - root)) nearest = p;
    const bool probed_there = std::fabs(nearest->friction - root) < options_.min_friction_step;
    if (probed_there || !budget_left) {
      const std::string why = probed_there ? std::string() : "the probe budget (" + std::to_string(max_probes_) + ") ran out; ";
      finish(line_se <= tol ? "matched" : "nearest", root, t, line_se,
             why + "the friction is the root of a line through " + std::to_string(near.size()) + " probes (+- " +
                 num(line_se, 2) + " in phi)");
      return;
    }
    // Keep clear of a (monotonic) bracket's ends so that a noisy end cannot stall it.
    if (dense->friction < loose->friction) {
      const double w = loose->friction - dense->friction;
      root = std::clamp(root, dense->friction + 0.1 * w, loose->friction - 0.1 * w);
    }
    next_ = root;
    return;
  }
  // 4. One-sided: step from the probe nearest the target side with a slope.
  const bool need_looser = !loose;  // every probe packs denser than the target
  const PackingProbe* from = need_looser ? dense : loose;
  const double bound = need_looser ? max_ : min_;
  if (const auto* b = curve_.at(bound); b && b->n_ok() && std::fabs(b->mean() - t) > std::max(tol, 2.0 * se(b))) {
    unreachable(!need_looser);
    return;
  }
  double slope = options_.default_slope;
  if (auto s = curve_.slope_near(from->friction); s && *s < 0.0) slope = *s;
  else if (hint_slope_ && *hint_slope_ < 0.0) slope = *hint_slope_;
  double f = from->friction + (t - from->mean()) / slope;
  // At least a friction step in the right direction, at most to the bound.
  if (need_looser) f = std::max(f, from->friction + options_.min_friction_step);
  else f = std::min(f, from->friction - options_.min_friction_step);
  f = std::clamp(f, min_, max_);
  if (const auto* b = curve_.at(bound); b && b->n_ok() && same_friction(f, bound)) {
    // The step ends at a bound already probed, which agrees with the target within its noise
    // (else it was refused above): the range ends here, and the bound's probe is the answer.
    const bool precise = std::fabs(b->mean() - t) <= tol && se_floored(b) <= tol;
    // Imprecise (two packings): one more probe a little inside the range, an independent draw
    // (a packing's phi does not keep its seed's offset from one friction to the next), so that
    // a bound that read high or low by chance does not decide on which side the target is.
    const double inside = need_looser ? bound - 0.05 * (max_ - min_) : bound + 0.05 * (max_ - min_);
    bool probed_inside = false;
    for (const auto* p : ok) probed_inside = probed_inside || std::fabs(p->friction - inside) <= 0.025 * (max_ - min_);
    if (!precise && budget_left && !probed_inside) {
      next_ = inside;
      return;
    }
    at_probe(precise ? "matched" : "nearest", b,
             "the target is at the end of the reachable range: packing friction " + num(bound) + " packs at " + num(b->mean()) +
                 " (+- " + num(se_floored(b), 2) + ")" +
                 (precise ? std::string()
                          : std::string("; the target may lie beyond it, ") +
                                (need_looser ? "model.preparation.max_packing_friction" : "model.preparation.min_packing_friction") +
                                " widens the range"));
    return;
  }
  if (curve_.at(f) || !budget_left) {
    // Nothing new to probe (at a bound already probed within its noise) or no budget left:
    // the slope's prediction is the answer.
    finish("predicted", f, t, std::nullopt,
           std::string(budget_left ? "" : "the probe budget (" + std::to_string(max_probes_) + ") ran out; ") +
               "the friction is a secant step of slope " + num(slope, 3) + " from the probe at " + num(from->friction));
    return;
  }
  next_ = f;
}

PreparationResult find_packing_friction(double target, double start_friction, double min_friction, double max_friction,
                                        const PreparationOptions& options, const std::function<PackingProbe(double)>& probe,
                                        const PackingCurve* known) {
  PackingFrictionSearch s(target, start_friction, min_friction, max_friction, options, known);
  while (auto f = s.next()) {
    PackingProbe p = probe(*f);
    p.friction = *f;
    s.tell(p);
  }
  return s.result();
}

// ------------------------------------------------------------------------------------------
// JSON

json to_json(const PackingCurve& curve) {
  json probes = json::array();
  for (const auto& p : curve.probes) {
    json phis = json::array();
    for (double v : p.packing_fractions) phis.push_back(std::isfinite(v) ? json(v) : json(nullptr));
    probes.push_back({{"friction", p.friction},
                      {"packing_fractions", phis},
                      {"mean", std::isfinite(p.mean()) ? json(p.mean()) : json(nullptr)},
                      {"core_seconds", p.core_seconds}});
  }
  return {{"probes", probes}};
}

PackingCurve packing_curve_from_json(const json& j, const std::string& where) {
  PackingCurve c;
  if (!j.is_object() || !j.contains("probes") || !j["probes"].is_array())
    throw InputError(where, "must be an object with a probes array", j.dump());
  for (std::size_t i = 0; i < j["probes"].size(); ++i) {
    const json& p = j["probes"][i];
    const std::string at = where + ".probes[" + std::to_string(i) + "]";
    if (!p.is_object() || !p.contains("friction") || !p["friction"].is_number() || !p.contains("packing_fractions") ||
        !p["packing_fractions"].is_array())
      throw InputError(at, "must have friction and packing_fractions", p.dump());
    PackingProbe probe;
    probe.friction = p["friction"].get<double>();
    for (const auto& v : p["packing_fractions"]) probe.packing_fractions.push_back(v.is_number() ? v.get<double>() : kNaN);
    probe.core_seconds = p.value("core_seconds", 0.0);
    c.add(probe);
  }
  return c;
}

json to_json(const PreparationResult& r) {
  auto opt = [](const std::optional<double>& v) { return v && std::isfinite(*v) ? json(*v) : json(nullptr); };
  return {{"status", r.status},
          {"message", r.message},
          {"target_packing_fraction", r.target},
          {"tolerance", r.tolerance},
          {"packing_friction", r.friction},
          {"expected_packing_fraction", opt(r.packing_fraction)},
          {"expected_packing_fraction_se", opt(r.packing_fraction_se)},
          {"friction_bounds", {r.min_friction, r.max_friction}},
          {"densest", opt(r.densest)},
          {"loosest", opt(r.loosest)},
          {"new_probes", r.new_probes},
          {"core_seconds", r.core_seconds},
          {"curve", to_json(r.curve)}};
}

PreparationResult preparation_result_from_json(const json& j, const std::string& where) {
  if (!j.is_object()) throw InputError(where, "must be an object", j.dump());
  auto opt = [&](const char* key) -> std::optional<double> {
    return j.contains(key) && j[key].is_number() ? std::optional<double>(j[key].get<double>()) : std::nullopt;
  };
  PreparationResult r;
  r.status = j.value("status", std::string("failed"));
  r.message = j.value("message", std::string());
  r.target = j.value("target_packing_fraction", 0.0);
  r.tolerance = j.value("tolerance", 0.0);
  r.friction = j.value("packing_friction", 0.0);
  r.packing_fraction = opt("expected_packing_fraction");
  r.packing_fraction_se = opt("expected_packing_fraction_se");
  if (j.contains("friction_bounds") && j["friction_bounds"].is_array() && j["friction_bounds"].size() == 2) {
    r.min_friction = j["friction_bounds"][0].get<double>();
    r.max_friction = j["friction_bounds"][1].get<double>();
  }
  r.densest = opt("densest");
  r.loosest = opt("loosest");
  r.new_probes = j.value("new_probes", 0);
  r.core_seconds = j.value("core_seconds", 0.0);
  if (j.contains("curve")) r.curve = packing_curve_from_json(j["curve"], where + ".curve");
  return r;
}

json to_json(const PreparationOutcome& o) {
  json j = {{"method", o.method}, {"packing_friction", o.packing_friction}};
  if (o.method == "matched") {
    j["target_packing_fraction"] = o.target ? json(*o.target) : json(nullptr);
    j["from_base_model"] = o.from_base_model;
    j["search"] = to_json(o.search);
  }
  return j;
}

// ------------------------------------------------------------------------------------------
// The cache

PreparationCache::PreparationCache(fs::path file) : file_(std::move(file)) {
  if (file_.empty() || !fs::exists(file_)) return;
  try {
    const json j = io::read_json(file_);
    if (j.value("format", std::string()) != "granevo-preparation-cache")
      throw InputError(file_.string(), "is not a granevo preparation cache", j.value("format", std::string("?")));
    for (const auto& c : j.at("curves")) {
      const std::string key = c.at("key").get<std::string>();
      curves_[key] = packing_curve_from_json(c, file_.string() + " curve " + key);
      if (c.contains("description")) descriptions_[key] = c["description"];
    }
    if (j.contains("results") && j["results"].is_object())
      for (const auto& [key, r] : j["results"].items()) {
        (void)preparation_result_from_json(r, file_.string() + " result " + key);  // checks it reads back
        results_[key] = r;
      }
  } catch (const std::exception& e) {
    curves_.clear();
    descriptions_.clear();
    results_.clear();
    warning_ = std::string("ignored the preparation cache: ") + e.what();
  }
}

std::optional<PackingCurve> PreparationCache::find(const std::string& key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (auto it = curves_.find(key); it != curves_.end()) return it->second;
  return std::nullopt;
}

std::size_t PreparationCache::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return curves_.size();
}

void PreparationCache::store(const std::string& key, const PackingCurve& curve, const json& description) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    PackingCurve& c = curves_[key];
    for (const auto& p : curve.probes) c.add(p);
    if (!description.is_null()) descriptions_[key] = description;
  }
  save();
}

void PreparationCache::store_result(const std::string& match_key, const PreparationResult& result) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    json r = to_json(result);
    r.erase("curve");
    results_[match_key] = r;
  }
  save();
}

std::optional<PreparationResult> PreparationCache::find_result(const std::string& match_key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (auto it = results_.find(match_key); it != results_.end()) return preparation_result_from_json(it->second);
  return std::nullopt;
}

void PreparationCache::save() const {
  if (file_.empty()) return;
  json curves = json::array();
  json results = json::object();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    results = json(results_);
    for (const auto& [key, c] : curves_) {
      json e = to_json(c);
      e["key"] = key;
      if (auto it = descriptions_.find(key); it != descriptions_.end()) e["description"] = it->second;
      curves.push_back(e);
    }
  }
  io::write_json(file_, {{"format", "granevo-preparation-cache"}, {"version", 1}, {"curves", curves}, {"results", results}});
}

// ------------------------------------------------------------------------------------------
// The model's preparation

std::optional<double> PreparationSpec::target_for(const Experiment& e) const {
  switch (target) {
    case Target::None: return std::nullopt;
    case Target::Value: return value;
    case Target::Measured:
      if (e.initial_density) return e.initial_density->packing_fraction();
      return std::nullopt;
  }
  return std::nullopt;
}

PreparationSpec preparation_spec(const json& j, const std::string& where) {
  PreparationSpec s;
  if (j.is_null()) return s;
  if (!j.is_object()) throw InputError(where, "must be an object {\"target_packing_fraction\": \"measured\" | number | \"none\", ...}", j.dump());
  io::JsonReader r(j, where);
  s.target = PreparationSpec::Target::Measured;
  if (r.has("target_packing_fraction")) {
    const json t = r.raw("target_packing_fraction");
    if (t.is_string() && t.get<std::string>() == "measured") {
      s.target = PreparationSpec::Target::Measured;
    } else if (t.is_string() && t.get<std::string>() == "none") {
      s.target = PreparationSpec::Target::None;
    } else if (t.is_number() && t.get<double>() > 0.2 && t.get<double>() < 0.9) {
      s.target = PreparationSpec::Target::Value;
      s.value = t.get<double>();
    } else {
      throw InputError(where + ".target_packing_fraction",
                       "must be \"measured\" (each experiment's initial_packing_fraction), a packing fraction in (0.2, 0.9) "
                       "or \"none\"",
                       t.dump());
    }
  }
  PreparationOptions& o = s.options;
  o.tolerance = r.number("tolerance", o.tolerance);
  o.max_probes = static_cast<int>(r.integer("max_probes", o.max_probes));
  o.max_derived_probes = static_cast<int>(r.integer("max_derived_probes", o.max_derived_probes));
  o.seed_sd_floor = r.number("seed_sd_floor", o.seed_sd_floor);
  if (r.has("probe_seeds")) {
    o.probe_seeds.clear();
    for (double v : r.numbers("probe_seeds")) {
      if (!(v >= 0.0 && v == std::floor(v))) throw InputError(where + ".probe_seeds", "must be whole numbers >= 0", to_message(v));
      o.probe_seeds.push_back(static_cast<std::uint64_t>(v));
    }
  }
  if (r.has("min_packing_friction"))
    s.min_friction = r.number("min_packing_friction", std::nullopt, [](double v) { return v >= 0.0 && v < 10.0; }, "must be in [0, 10)");
  if (r.has("max_packing_friction"))
    s.max_friction = r.number("max_packing_friction", std::nullopt, [](double v) { return v > 0.0 && v < 10.0; }, "must be in (0, 10)");
  r.finish();
  o.validate(where);
  if (s.min_friction && s.max_friction && !(*s.max_friction > *s.min_friction))
    throw InputError(where + ".max_packing_friction", "must be > min_packing_friction " + to_message(*s.min_friction),
                     to_message(*s.max_friction));
  return s;
}

json to_json(const PreparationSpec& s) {
  if (!s.matches()) return json::object({{"target_packing_fraction", "none"}});
  json j = {{"target_packing_fraction", s.target == PreparationSpec::Target::Value ? json(s.value) : json("measured")}};
  const PreparationOptions d;
  if (s.options.tolerance != d.tolerance) j["tolerance"] = s.options.tolerance;
  if (s.options.max_probes != d.max_probes) j["max_probes"] = s.options.max_probes;
  if (s.options.max_derived_probes != d.max_derived_probes) j["max_derived_probes"] = s.options.max_derived_probes;
  if (s.options.probe_seeds != d.probe_seeds) j["probe_seeds"] = s.options.probe_seeds;
  if (s.options.seed_sd_floor != d.seed_sd_floor) j["seed_sd_floor"] = s.options.seed_sd_floor;
  if (s.min_friction) j["min_packing_friction"] = *s.min_friction;
  if (s.max_friction) j["max_packing_friction"] = *s.max_friction;
  return j;
}

ModelSpec with_matched_preparation(const ModelSpec& model, std::optional<double> value) {
  ModelSpec m = model;
  json p = m.preparation.is_object() ? m.preparation : json::object();
  p["target_packing_fraction"] = value ? json(*value) : json("measured");
  m.preparation = p;
  (void)preparation_spec(m.preparation);  // validates
  return m;
}

json packing_protocol(const json& protocol) {
  json p = protocol;
  if (p.contains("packing") && p["packing"].is_object()) p["packing"].erase("friction");
  if (p.contains("loading") && p["loading"].is_object()) {
    const json pressure = p["loading"].value("confining_pressure_Pa", json(nullptr));
    p["loading"] = json::object({{"confining_pressure_Pa", pressure}});
  }
  p.erase("analysis");
  if (p.contains("contact") && p["contact"].is_object()) p["contact"].erase("friction");
  if (p.contains("deck") && p["deck"].is_object() && p["deck"].contains("fragments") && p["deck"]["fragments"].is_array()) {
    json kept = json::array();
    for (const auto& f : p["deck"]["fragments"]) {
      const std::string hook = f.is_object() ? f.value("hook", std::string()) : std::string();
      if (hook != "after_packing" && hook != "before_shear" && hook != "finish") kept.push_back(f);
    }
    p["deck"]["fragments"] = kept;
  }
  return p;
}

std::string shape_words(const geometry::Cluster& cluster) {
  const int n = static_cast<int>(cluster.size());
  if (n == 1) return "spheres";
  if (n == 2) return "dimers";
  const geometry::Descriptors d = geometry::describe(cluster);
  if (n == 3 && d.bond_angle_rad) {
    const double deg = *d.bond_angle_rad * 180.0 / M_PI;
    if (d.contacts == 3 || std::fabs(deg - 60.0) < 0.5) return "triangle trimers";
    if (std::fabs(deg - 180.0) < 0.5) return "straight trimers";
    return "trimers (bond angle " + num(deg, 3) + " deg)";
  }
  if (n == 4 && d.contacts == 6) return "tetrahedra";
  return std::to_string(n) + "-sphere clumps";
}

}  // namespace granevo::calibration
