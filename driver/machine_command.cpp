// `granevo bench machine [--json] [--refresh]`: this machine's cost figures for the run plan
// (core-microseconds per sphere-step and the fixed cost per run), measured once by a short
// calibration run and cached per host and CPU model; benchmarks record them as the machine
// reference figure.
#include <iostream>

#include "commands.hpp"
#include "granevo/runs/cost_model.hpp"

namespace granevo::driver {

void add_machine_bench_command(CLI::App& app) {
  CLI::App* bench = app.get_subcommand("bench");
  struct Args {
    bool json = false, refresh = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* m = bench->add_subcommand(
      "machine", "This machine's DEM cost per sphere-step and per run (measured once, cached; the run plan uses it)");
  m->add_flag("--json", a->json, "Print JSON");
  m->add_flag("--refresh", a->refresh, "Measure again (a few core-seconds) instead of reading the cache");
  m->callback([a] {
    const runs::MachineFigures f = runs::machine_figures(true, a->refresh);
    if (a->json) {
      nlohmann::json j = f.to_json();
      j["cache"] = runs::machine_cache_path().string();
      std::cout << j.dump(2) << "\n";
      return;
    }
    std::cout << "host " << f.host << " (" << f.cpu_model << ")\n"
              << "  " << f.microseconds_per_sphere_step << " core-microseconds per sphere-step, " << f.fixed_core_seconds
              << " core-seconds fixed per run (" << f.source << (f.measured_at.empty() ? "" : " " + f.measured_at)
              << ", load " << f.load_before << " -> " << f.load_after << ")\n"
              << "  cache: " << runs::machine_cache_path().string() << "\n";
  });
}

}  // namespace granevo::driver
