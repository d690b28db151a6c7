// DIR/report.md: what a user opens to understand a campaign.
#include <cmath>
#include <cstdlib>
#include <iomanip>
#include <map>
#include <sstream>

#include "granevo/campaign/campaign.hpp"
#include "granevo/campaign/ledger.hpp"
#include "granevo/io/data_paths.hpp"
#include "granevo/io/files.hpp"

namespace granevo::campaign {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

double median_of_sorted(const std::vector<double>& v) {
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string fmt(double v, int precision = 4) {
  std::ostringstream out;
  out << std::setprecision(precision) << v;
  return out.str();
}

std::string make_plots(const fs::path& dir) {
  fs::path script;
  try {
    script = io::data_path("scripts/plot/campaign.py");
  } catch (const std::exception& e) {
    return e.what();
  }
  const std::string python = "/usr/bin/python3";
  if (!fs::exists(python)) return "plots skipped: /usr/bin/python3 not found (apt-get install python3-matplotlib)";
  const std::string command = python + " " + quote(script.string()) + " " + quote(dir.string()) + " >" +
                              quote((dir / "plots.log").string()) + " 2>&1";
  if (std::system(command.c_str()) != 0) return "plots failed: see " + (dir / "plots.log").string();
  return "";
}

}  // namespace

std::string write_report(const fs::path& dir, bool plots) {
  const std::string plot_note = plots ? make_plots(dir) : "";
  const json config = io::read_json(dir / "config.json");
  const json header = io::read_json(dir / "campaign.json");
  const json checkpoint = io::read_json(dir / "checkpoint.json");
  const auto records = read_ledger(dir / "evaluations.jsonl");
  const double scale = header.value("display_scale", 1.0);
  const bool maximise = header.value("sense", "minimise") == "maximise";
  const bool dem = header.value("dem", header.value("quantity", "") == "youngs_modulus_Pa");
  const bool noisy = header.value("noisy", dem);
  const std::string unit = header.value("display_unit", std::string(dem ? " MPa" : ""));
  const json second = header.value("second", json());

  std::vector<const json*> evaluations, failed;
  // generation -> the search distribution's centre after it (centres.jsonl; the last line of a generation wins)
  std::map<long, json> centres;
  if (fs::exists(dir / "centres.jsonl")) {
    std::istringstream in(io::read_text(dir / "centres.jsonl"));
    for (std::string line; std::getline(in, line);) {
      if (line.empty()) continue;
      try {
        const json c = json::parse(line);
        centres[c.at("generation").get<long>()] = c;
      } catch (const std::exception&) {
        // a torn last line (killed mid-write): the generation is redone on resume
      }
    }
  }
  double core_seconds = 0, final_core_seconds = 0;
  for (const auto& r : records)
    if (r.value("stage", "") == "final") final_core_seconds += r.value("core_seconds", 0.0);
  const json* best = nullptr;
  std::map<long, std::vector<const json*>> by_generation;
  for (const auto& r : records) {
    if (r.value("kind", "") != "evaluation") continue;
    evaluations.push_back(&r);
    core_seconds += r.value("core_seconds", 0.0);
    by_generation[r["generation"].get<long>()].push_back(&r);
    if (r["status"] != "ok") {
      failed.push_back(&r);
      continue;
    }
    if (!best || r["fitness"].get<double>() < (*best)["fitness"].get<double>()) best = &r;
  }
  auto q = [&](const json& r) {
    std::string s = fmt(r["quantity"].get<double>() * scale, 5) + unit;
    if (r["quantity_stderr"].is_number()) s += " +- " + fmt(r["quantity_stderr"].get<double>() * scale, 2) + unit;
    return s;
  };

  std::ostringstream md;
  md << "# " << header.value("name", "granevo campaign") << "\n\n";
  md << "| | |\n|---|---|\n";
  md << "| objective | " << (maximise ? "maximise " : "minimise ") << header.value("quantity_label", "") << " (`"
     << header.value("objective", "") << "`) |\n";
  if (second.is_object()) {
    md << "| second objective | " << (second.value("sense", "") == "maximise" ? "maximise " : "minimise ")
       << second.value("quantity_label", "") << " (`" << second.value("objective", "") << "`) |\n";
    const auto scales = second.value("scales", std::vector<double>{1, 1});
    md << "| two-objective mode | fitness = " << fmt(second.value("weight", 0.5)) << " x first / " << fmt(scales.at(0))
       << " + " << fmt(1 - second.value("weight", 0.5)) << " x second / " << fmt(scales.at(1))
       << " (maximised quantities negated); the Pareto front of every evaluated candidate is below |\n";
  }
  md << "| particle | " << config.value("n_spheres", 0) << " spheres, " << 2 * (config.value("n_spheres", 1) - 1)
     << " blueprint angles |\n";
  md << "| status | "
     << (checkpoint.contains("termination") ? (checkpoint.value("finished", false) ? "finished: " : "paused: ") +
                                                  checkpoint["termination"].get<std::string>()
                                            : std::string("running (or killed): continue with `granevo resume ") +
                                                  dir.string() + "`")
     << " |\n";
  md << "| evaluations | " << evaluations.size() << " in " << by_generation.size() << " generations"
     << (failed.empty() ? "" : ", " + std::to_string(failed.size()) + " failed") << " |\n";
  if (dem) {
    const json fitness = config.value("fitness", json::object());
    md << "| replicates | " << fitness.value("replicates", 1) << " packing(s) per candidate"
       << (fitness.value("common_random_numbers", true) ? ", common random numbers (same seeds for every candidate)"
                                                         : ", fresh seeds per candidate")
       << " |\n";
    const json tri = config.value("triaxial", json::object());
    const int clumps = tri.contains("particles") ? tri["particles"].value("count", 300) : 300;
    md << "| packing | " << clumps << " clumps per packing |\n";
  }
  if (config.contains("geometry") && config["geometry"].value("snap_gap", 0.0) > 0)
    md << "| snap | near-contacts with gaps below " << fmt(config["geometry"]["snap_gap"].get<double>())
       << " d are closed before each evaluation (geometry::snap_blueprint) |\n";
  if (config.contains("fitness") && config["fitness"].contains("racing") &&
      config["fitness"]["racing"].value("enabled", false))
    md << "| racing | candidates whose side of the selection boundary is uncertain get more packings, up to "
       << config["fitness"]["racing"].value("max_replicates", 4) << " |\n";
  md << "| cost | " << fmt(core_seconds / 3600.0, 3) << " core-hours of search evaluations";
  if (final_core_seconds > 0) md << " + " << fmt(final_core_seconds / 3600.0, 3) << " of the final stage";
  md << " |\n\n";

  md << "## Best particle\n\n";
  if (best) {
    const json& d = (*best)["descriptors"];
    md << "**" << q(*best) << "** (" << (*best)["id"].get<std::string>() << ", evaluation "
       << (*best)["evaluation"].get<long>() << ")\n\n";
    md << "- angles (theta, phi pairs, rad): `";
    const auto angles = (*best)["blueprint"]["angles"].get<std::vector<double>>();
    for (std::size_t i = 0; i < angles.size(); ++i) md << (i ? ", " : "") << fmt(angles[i], 6);
    md << "`\n";
    md << "- aspect ratio " << fmt(d["aspect_ratio"].get<double>()) << ", " << d["contacts"].get<int>()
       << " contacts, radius of gyration " << fmt(d["radius_of_gyration"].get<double>()) << " (unit-diameter spheres)";
    if (d["bond_angle_rad"].is_number())
      md << ", bond angle " << fmt(d["bond_angle_rad"].get<double>() * 180 / M_PI) << " deg (paper's theta = "
         << fmt(d["bond_angle_rad"].get<double>() / 2) << " rad; 0.524 triangle, 1.571 rod)";
    // With noise the search distribution's centre is the better estimate of the answer.
    if (fs::exists(dir / "best.json")) {
      const json b = io::read_json(dir / "best.json");
      if (b.contains("optimizer_mean_descriptors")) {
        const json& m = b["optimizer_mean_descriptors"];
        md << "\n- the search distribution's centre (`optimizer_mean_angles` in `best.json`): aspect ratio "
           << fmt(m["aspect_ratio"].get<double>()) << ", " << m["contacts"].get<int>() << " contacts";
        if (m["bond_angle_rad"].is_number()) md << ", bond angle " << fmt(m["bond_angle_rad"].get<double>() * 180 / M_PI) << " deg";
      }
    }
    md << "\n- shape files: `best.json`, `best.stl` (mm, for 3-D printing), `best.vtk` (ParaView); "
          "every generation's best in `shapes/`\n\n";
    if (noisy)
      md << "The fitness is noisy (each packing is one random realisation). The best single evaluation is the minimum "
            "of many noisy values, so it is optimistic by about one standard error; compare shapes by their "
            "standard errors, not by rank alone.\n\n";
  } else {
    md << "No successful evaluation yet.\n\n";
  }

  // The final stage: the re-measured winner is the answer of a noisy campaign.
  if (fs::exists(dir / "final.json")) {
    const json f = io::read_json(dir / "final.json");
    md << "## Final stage: the most promising shapes re-measured\n\n";
    md << f["finalists"].size() << " shapes, each on " << f.value("replicates_per_shape", 0)
       << " fresh packings (seeds the search never used). Standard errors from the pooled packing noise.\n\n";
    md << "| shape | re-measured | search value | contacts | aspect ratio |"
       << (config.value("n_spheres", 0) == 3 ? " bond angle (deg) |" : "") << "\n|---|---|---|---|---|"
       << (config.value("n_spheres", 0) == 3 ? "---|" : "") << "\n";
    std::vector<int> order = f.value("order", std::vector<int>{});
    for (int k : order) {
      const json& e = f["finalists"][k];
      std::string val = e["quantity"].is_number() ? fmt(e["quantity"].get<double>() * scale, 5) + unit : "-";
      if (e["quantity_stderr"].is_number()) val += " +- " + fmt(e["quantity_stderr"].get<double>() * scale, 2) + unit;
      if (e.contains("quantity2") && e["quantity2"].is_number() && second.is_object())
        val += "; " + fmt(e["quantity2"].get<double>() * second.value("display_scale", 1.0), 5) +
               second.value("display_unit", std::string());
      const json& d = e["descriptors"];
      md << "| " << e["label"].get<std::string>() << " | " << val << " | "
         << (e["search_fitness"].is_number() ? fmt(e["search_fitness"].get<double>(), 5) + " (fitness)" : "-") << " | "
         << d["contacts"].get<int>() << " | " << fmt(d["aspect_ratio"].get<double>()) << " |";
      if (config.value("n_spheres", 0) == 3)
        md << " " << (d["bond_angle_rad"].is_number() ? fmt(d["bond_angle_rad"].get<double>() * 180 / M_PI) : "-") << " |";
      md << "\n";
    }
    if (f["winner"].is_object())
      md << "\n**Winner: " << f["winner"]["label"].get<std::string>() << "**, better than the runner-up ("
         << (f["winner"]["runner_up"].is_string() ? f["winner"]["runner_up"].get<std::string>() : std::string("-"))
         << ") with probability " << fmt(f["winner"].value("probability_better_than_runner_up_shrunk", 1.0), 3)
         << " (empirical Bayes: the finalists' means shrunk towards each other by the share of their spread that the "
            "noise explains; " << fmt(f["winner"].value("probability_better_than_runner_up", 1.0), 3)
         << " without shrinkage, which is overconfident: the finalists are the best of many noisy values). Its "
            "blueprint is `final.json` -> winner.angles.\n\n";
  }

  // Two objectives: the non-dominated candidates.
  if (second.is_object()) {
    const bool max2 = second.value("sense", "") == "maximise";
    const double scale2 = second.value("display_scale", 1.0);
    const std::string unit2 = second.value("display_unit", std::string());
    std::vector<const json*> ok;
    for (const json* r : evaluations)
      if ((*r)["status"] == "ok" && (*r)["quantity2"].is_number()) ok.push_back(r);
    auto better_or_equal = [&](const json& a, const json& b) {  // a at least as good as b in both
      const double a1 = a["quantity"].get<double>(), b1 = b["quantity"].get<double>();
      const double a2 = a["quantity2"].get<double>(), b2 = b["quantity2"].get<double>();
      return (maximise ? a1 >= b1 : a1 <= b1) && (max2 ? a2 >= b2 : a2 <= b2);
    };
    std::vector<const json*> front;
    for (const json* a : ok) {
      bool dominated = false;
      for (const json* b : ok)
        if (b != a && better_or_equal(*b, *a) && !better_or_equal(*a, *b)) {
          dominated = true;
          break;
        }
      if (!dominated) front.push_back(a);
    }
    std::stable_sort(front.begin(), front.end(),
                     [](const json* a, const json* b) { return (*a)["quantity"].get<double>() < (*b)["quantity"].get<double>(); });
    md << "## Pareto front\n\n![pareto](pareto.png)\n\n" << front.size() << " of " << ok.size()
       << " evaluated candidates are not dominated (no other is at least as good in both objectives and better in one). "
          "With a noisy fitness each point carries its standard error: neighbours on the front within their errors "
          "are not resolved.\n\n";
    md << "| candidate | " << header.value("quantity_label", "") << " | " << second.value("quantity_label", "")
       << " | contacts | aspect ratio |\n|---|---|---|---|---|\n";
    for (const json* r : front) {
      std::string v2 = fmt((*r)["quantity2"].get<double>() * scale2, 5) + unit2;
      if ((*r)["quantity2_stderr"].is_number()) v2 += " +- " + fmt((*r)["quantity2_stderr"].get<double>() * scale2, 2) + unit2;
      md << "| " << (*r)["id"].get<std::string>() << " | " << q(*r) << " | " << v2 << " | "
         << (*r)["descriptors"]["contacts"].get<int>() << " | " << fmt((*r)["descriptors"]["aspect_ratio"].get<double>())
         << " |\n";
    }
    md << "\n";
  }

  md << "## Convergence\n\n![convergence](convergence.png)\n\n";
  // Where the population is, not only its luckiest member: with a noisy fitness the median
  // shape of a generation shows the drift (trimers: the bond angle; otherwise the aspect ratio).
  const bool trimer = config.value("n_spheres", 0) == 3;
  const char* shape_key = trimer ? "bond_angle_rad" : "aspect_ratio";
  const double shape_scale = trimer ? 180 / M_PI : 1.0;
  md << "| generation | candidates | simulations | best in generation | median | best so far | median "
     << (trimer ? "bond angle (deg)" : "aspect ratio") << " | centre after it: " << (trimer ? "bond angle" : "aspect ratio")
     << ", contacts, sigma |\n|---|---|---|---|---|---|---|---|\n";
  double best_so_far = NAN;
  for (const auto& [g, rs] : by_generation) {
    std::vector<double> values, shapes;
    const json* gen_best = nullptr;
    for (const json* r : rs) {
      const json& d = (*r)["descriptors"];
      if (d.is_object() && d.contains(shape_key) && d[shape_key].is_number())
        shapes.push_back(d[shape_key].get<double>() * shape_scale);
      if ((*r)["status"] == "ok") {
        values.push_back((*r)["quantity"].get<double>());
        if (!gen_best || (*r)["fitness"].get<double>() < (*gen_best)["fitness"].get<double>()) gen_best = r;
      }
    }
    std::sort(values.begin(), values.end());
    std::sort(shapes.begin(), shapes.end());
    if (gen_best) {
      const double v = (*gen_best)["quantity"].get<double>();
      if (std::isnan(best_so_far) || (maximise ? v > best_so_far : v < best_so_far)) best_so_far = v;
    }
    std::size_t simulations = 0;
    for (const json* r : rs) simulations += (*r)["replicates"].size();
    std::string centre = "-";
    if (centres.count(g)) {
      const json& c = centres.at(g);
      const json& d = c["mean_descriptors"];
      centre = (d.contains(shape_key) && d[shape_key].is_number() ? fmt(d[shape_key].get<double>() * shape_scale, 4) : "-") +
               ", " + std::to_string(d["contacts"].get<int>()) + ", " + fmt(c["sigma"].get<double>(), 3);
    }
    md << "| " << g << " | " << rs.size() << " | " << simulations << " | " << (gen_best ? q(*gen_best) : "-") << " | "
       << (values.empty() ? "-" : fmt(median_of_sorted(values) * scale, 5) + unit) << " | "
       << (std::isnan(best_so_far) ? "-" : fmt(best_so_far * scale, 5) + unit) << " | "
       << (shapes.empty() ? "-" : fmt(median_of_sorted(shapes), 4)) << " | " << centre << " |\n";
  }
  md << "\n## Fitness landscape seen so far\n\n![landscape](landscape.png)\n\n";
  if (!plot_note.empty()) md << "_" << plot_note << "_\n\n";
  if (!failed.empty()) {
    md << "## Failed evaluations\n\nScored last, so the search went on.\n\n| id | message |\n|---|---|\n";
    for (const json* r : failed) md << "| " << (*r)["id"].get<std::string>() << " | " << (*r)["message"].get<std::string>() << " |\n";
    md << "\n";
  }
  md << "## Files\n\n| file | what |\n|---|---|\n"
     << "| `evaluations.jsonl` | the ledger: one JSON line per replicate and per candidate, written as each finishes |\n"
     << "| `checkpoint.json` | the optimiser's full state after the last complete generation |\n"
     << "| `best.json` | the best particle: fitness, angles, centres, descriptors |\n"
     << "| `final.json` | the final stage (when configured): finalists, their re-measured values, the winner |\n"
     << "| `best.stl`, `best.vtk` | the best shape (STL in mm) |\n"
     << "| `shapes/` | the best shape of every generation (VTK; STL where it was a new best) |\n"
     << "| `convergence.png`, `landscape.png` | the plots above |\n"
     << "| `centres.jsonl` | the search distribution's centre after every generation (angles, descriptors, sigma) |\n"
     << "| `campaign.log` | progress lines |\n";
  if (dem) md << "| `runs/` | one folder per simulation: deck, LIGGGHTS log, stress-strain CSV, result |\n";
  io::write_text(dir / "report.md", md.str());
  return plot_note;
}

}  // namespace granevo::campaign
