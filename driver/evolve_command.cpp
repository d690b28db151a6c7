// `granevo evolve CONFIG --out DIR`, `granevo resume DIR`, `granevo report DIR`: evolution
// campaigns, serial or as an MPI batch job (`mpirun -np P granevo evolve ...`: rank 0
// schedules, ranks 1..P-1 evaluate).
#include <unistd.h>

#include <chrono>
#include <iostream>

#include "commands.hpp"
#include "granevo/campaign/campaign.hpp"
#include "granevo/campaign/mpi.hpp"
#include "granevo/error.hpp"
#include "granevo/io/files.hpp"

namespace granevo::driver {
namespace {

namespace fs = std::filesystem;
using campaign::Campaign;

struct EvolveArgs {
  std::string config;
  std::string out;
  std::string dir;
  bool quiet = false;
};

campaign::CampaignCallbacks progress_printer(bool quiet) {
  campaign::CampaignCallbacks callbacks;
  if (quiet) return callbacks;
  // A live line on a terminal (10 updates a second at most), plain lines every 2 s otherwise.
  const bool tty = ::isatty(STDERR_FILENO);
  auto last = std::make_shared<std::chrono::steady_clock::time_point>();
  callbacks.progress = [tty, last](const campaign::Progress& p) {
    const auto now = std::chrono::steady_clock::now();
    if (now - *last < (tty ? std::chrono::milliseconds(100) : std::chrono::milliseconds(2000))) return;
    *last = now;
    if (tty) std::cerr << "\r\033[K" << p.line << std::flush;
    else std::cerr << p.line << '\n';
  };
  return callbacks;
}

void print_summary(const campaign::CampaignSummary& s, const campaign::Objective& objective, bool tty_line_open) {
  if (tty_line_open) std::cerr << '\n';
  std::cout << "campaign " << s.directory.string() << ": " << s.termination << "\n"
            << "  evaluations: " << s.evaluations << " (" << s.evaluated_now << " now, " << s.failed << " failed), "
            << s.generations << " generations, " << s.core_hours << " core-hours\n";
  if (!s.best_id.empty()) {
    // In the unit of the objective's label (MPa for the DEM modulus), as in the progress line.
    const std::string unit = objective.dem ? " MPa" : "";
    std::cout << "  best: " << s.best_quantity * objective.display_scale;
    if (s.best_stderr > 0) std::cout << " +- " << s.best_stderr * objective.display_scale;
    std::cout << unit << " (" << s.best_id << ")\n";
  }
  std::cout << "  report: " << (s.directory / "report.md").string() << "\n  best:   "
            << (s.directory / "best.json").string() << "\n";
}

/// Runs a campaign serially or, under mpirun, with rank 0 scheduling. `open` builds the
/// campaign on rank 0 (create or resume) and may throw for bad input.
int run_campaign(const std::function<Campaign()>& open, bool quiet) {
  if (!campaign::mpi::launched_under_mpirun()) {
    Campaign c = open();
    const auto fitness = campaign::make_fitness(c.config(), c.directory());
    campaign::SerialEvaluator serial;
    print_summary(c.run(serial, *fitness, progress_printer(quiet)), c.config().objective(),
                  !quiet && ::isatty(STDERR_FILENO));
    return 0;
  }
  campaign::mpi::Session session;
  std::optional<Campaign> c;
  std::string error, setup;
  if (session.rank() == 0) {
    // Rank 0 prints a bad input's error itself, before the other ranks learn of it: once one
    // rank exits non-zero mpirun may kill the rest, and a message printed later (after the
    // exception unwound to main) could be lost. Exit codes are those of main: 3 unreadable, 2 bad.
    try {
      c.emplace(open());
      setup = nlohmann::json{{"config", c->config().to_json()}, {"dir", c->directory().string()}}.dump();
    } catch (const std::exception& e) {
      error = dynamic_cast<const io::IoError*>(&e) ? "3" : "2";
      std::cerr << "granevo: error: " << e.what() << std::endl;
    }
  }
  error = session.broadcast(error);
  if (!error.empty()) return std::stoi(error);
  const auto setup_json = nlohmann::json::parse(session.broadcast(setup));
  const auto config = campaign::CampaignConfig::from_json(setup_json["config"], "");
  const fs::path dir = setup_json["dir"].get<std::string>();
  const auto fitness = campaign::make_fitness(config, dir);
  if (session.rank() != 0) {
    campaign::mpi::serve(session, *fitness);
    return 0;
  }
  campaign::mpi::MpiEvaluator evaluator(session);
  std::cerr << "granevo: MPI batch job, " << session.size() << " ranks (1 scheduler, "
            << evaluator.concurrency() << " evaluating)\n";
  campaign::CampaignSummary summary;
  try {
    summary = c->run(evaluator, *fitness, progress_printer(quiet));
  } catch (...) {
    evaluator.shutdown();
    throw;
  }
  evaluator.shutdown();
  print_summary(summary, c->config().objective(), !quiet && ::isatty(STDERR_FILENO));
  return 0;
}

}  // namespace

void add_evolve_commands(CLI::App& app) {
  auto args = std::make_shared<EvolveArgs>();
  CLI::App* evolve = app.add_subcommand("evolve", "Run an evolution campaign from a JSON configuration");
  evolve->add_option("config", args->config, "Campaign configuration (see examples/evolve_*.json)")->required();
  evolve->add_option("--out", args->out, "Folder for the campaign's ledger, checkpoint and reports")->required();
  evolve->add_flag("--quiet", args->quiet, "No progress lines");
  evolve->callback([args] {
    const int rc = run_campaign(
        [args] {
          const auto config = campaign::CampaignConfig::from_json(io::read_json(args->config), "");
          (void)campaign::make_fitness(config, args->out);  // a bad triaxial section fails before the folder exists
          return Campaign::create(config, args->out);
        },
        args->quiet);
    exit_code() = rc;
  });

  CLI::App* resume = app.add_subcommand("resume", "Continue a campaign that was stopped or killed");
  resume->add_option("dir", args->dir, "The campaign folder (given as --out to evolve)")->required();
  resume->add_flag("--quiet", args->quiet, "No progress lines");
  resume->callback([args] {
    const int rc = run_campaign([args] { return Campaign::open(args->dir); }, args->quiet);
    exit_code() = rc;
  });

  CLI::App* report = app.add_subcommand("report", "Rewrite a campaign's report.md and plots from its files");
  report->add_option("dir", args->dir, "The campaign folder")->required();
  report->callback([args] {
    if (!fs::exists(fs::path(args->dir) / "config.json"))
      throw InputError(args->dir + ": holds no campaign (no config.json)");
    const std::string note = campaign::write_report(args->dir, true);
    std::cout << "wrote " << (fs::path(args->dir) / "report.md").string() << (note.empty() ? "" : " (" + note + ")")
              << "\n";
  });
}

}  // namespace granevo::driver
