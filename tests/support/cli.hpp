#pragma once
// Runs the granevo command line from a test and captures what it printed.
//   auto r = granevo::testing::run_cli({"shape", "--shape", "tetra", "--json"});
//   CHECK(r.exit_code == 0);
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace granevo::testing {

struct CliResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};

inline std::string shell_quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

/// Runs `granevo ARGS...` (the build's binary) with stdout and stderr captured.
inline CliResult run_cli(const std::vector<std::string>& args, const std::string& prefix = "") {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("granevo_cli_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::string command = prefix + shell_quote(GRANEVO_CLI_PATH);
  for (const auto& a : args) command.append(" ").append(shell_quote(a));
  // (appended piecewise: GCC 12 warns falsely on "literal" + std::string&&)
  command.append(" >").append(shell_quote((dir / "out").string()));
  command.append(" 2>").append(shell_quote((dir / "err").string()));
  const int status = std::system(command.c_str());
  CliResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  auto slurp = [](const fs::path& p) {
    std::ifstream in(p);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  };
  r.out = slurp(dir / "out");
  r.err = slurp(dir / "err");
  fs::remove_all(dir);
  return r;
}

}  // namespace granevo::testing
