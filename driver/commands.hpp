#pragma once
/// The granevo command's subcommands. Each registers itself on the app and runs when chosen;
/// the library does the work, these files only parse, call and print.
#include <CLI/CLI.hpp>
#include <string>
#include <vector>

namespace granevo::driver {

/// The exit code a command asks for (0 unless set); main() returns it after parsing.
inline int& exit_code() {
  static int code = 0;
  return code;
}

/// The command line after the program name (the subcommand and its arguments), as main() got
/// it (after `granevo resume DIR` of a calibration folder: the saved command).
inline std::vector<std::string>& command_line() {
  static std::vector<std::string> line;
  return line;
}

/// `granevo resume DIR` of a compare / diagnose / calibrate folder: the saved command line
/// (DIR/command.json) with `extra` appended, after changing to the folder it was started in.
/// Empty when DIR holds no saved command (then `resume` resumes a campaign).
[[nodiscard]] std::vector<std::string> saved_command_line(const std::string& dir, const std::vector<std::string>& extra);

void add_shape_command(CLI::App& app);
void add_bench_command(CLI::App& app);
void add_evolve_commands(CLI::App& app);  // evolve, resume, report
void add_triaxial_command(CLI::App& app);
void add_compare_command(CLI::App& app);    // model versus measurement
void add_diagnose_command(CLI::App& app);
void add_calibrate_command(CLI::App& app);
void add_synthesize_command(CLI::App& app);
void add_machine_bench_command(CLI::App& app);  // `bench machine` (after add_bench_command)
void add_effects_command(CLI::App& app);     // the effect library, checked

}  // namespace granevo::driver
