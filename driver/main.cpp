// granevo: designs granular materials by artificial evolution. See `granevo --help`.
#include <CLI/CLI.hpp>
#include <iostream>
#include <string>
#include <vector>

#include "commands.hpp"
#include "granevo/error.hpp"
#include "granevo/io/files.hpp"

int main(int argc, char** argv) {
  CLI::App app{"granevo: design granular materials by artificial evolution\n"
               "(Miskin & Jaeger, Nature Materials 2013, reproduced and extended)",
               "granevo"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "granevo 0.1.0");
  granevo::driver::add_shape_command(app);
  granevo::driver::add_bench_command(app);
  granevo::driver::add_evolve_commands(app);
#ifdef GRANEVO_WITH_DEM
  granevo::driver::add_triaxial_command(app);
  granevo::driver::add_compare_command(app);
  granevo::driver::add_diagnose_command(app);
  granevo::driver::add_calibrate_command(app);
  granevo::driver::add_synthesize_command(app);
  granevo::driver::add_machine_bench_command(app);
  granevo::driver::add_effects_command(app);
#endif
  // `granevo resume DIR` of a compare / diagnose / calibrate folder re-runs its saved command
  // (finished runs come from DIR/runs.jsonl); a campaign folder goes to the campaign resume.
  std::vector<std::string> line(argv + 1, argv + argc);
  if (line.size() >= 2 && line[0] == "resume") {
    try {
      auto saved = granevo::driver::saved_command_line(line[1], {line.begin() + 2, line.end()});
      if (!saved.empty()) line = std::move(saved);
    } catch (const std::exception& e) {
      std::cerr << "granevo: error: " << e.what() << '\n';
      return 2;
    }
  }
  granevo::driver::command_line() = line;
  std::vector<std::string> arguments{argv[0]};
  arguments.insert(arguments.end(), line.begin(), line.end());
  std::vector<char*> pointers;
  for (auto& a : arguments) pointers.push_back(a.data());
  argc = static_cast<int>(pointers.size());
  argv = pointers.data();
  if (argc > 1 && argv[1][0] != '-') {
    bool known = false;
    std::string names;
    for (const CLI::App* sub : app.get_subcommands({})) {
      known = known || sub->get_name() == argv[1];
      names += (names.empty() ? "" : ", ") + sub->get_name();
    }
    if (!known) {
      std::cerr << "granevo: error: unknown command '" << argv[1] << "' (commands: " << names << ")\n";
      return 2;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::RuntimeError& e) {  // a command's own non-zero exit (e.g. a failed evaluation)
    return e.get_exit_code();
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);  // --help, --version
    std::cerr << "granevo: error: " << e.what() << " (see --help)\n";
    return e.get_exit_code();
  } catch (const granevo::InputError& e) {
    std::cerr << "granevo: error: " << e.what() << '\n';
    return 2;
  } catch (const granevo::io::IoError& e) {
    std::cerr << "granevo: error: " << e.what() << '\n';
    return 3;
  } catch (const std::exception& e) {
    std::cerr << "granevo: internal error: " << e.what() << '\n';
    return 4;
  }
  return granevo::driver::exit_code();
}
