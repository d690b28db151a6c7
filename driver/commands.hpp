#pragma once
/// The granevo command's subcommands. Each registers itself on the app and runs when chosen;
/// the library does the work, these files only parse, call and print.
#include <CLI/CLI.hpp>

namespace granevo::driver {

/// The exit code a command asks for (0 unless set); main() returns it after parsing.
inline int& exit_code() {
  static int code = 0;
  return code;
}

void add_shape_command(CLI::App& app);
void add_bench_command(CLI::App& app);
void add_evolve_commands(CLI::App& app);  // evolve, resume, report
void add_triaxial_command(CLI::App& app);
void add_compare_command(CLI::App& app);    // model versus measurement
void add_diagnose_command(CLI::App& app);
void add_calibrate_command(CLI::App& app);
void add_synthesize_command(CLI::App& app);
void add_effects_command(CLI::App& app);     // the effect library, checked

}  // namespace granevo::driver
