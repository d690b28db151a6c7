// granevo-dem-worker JOB.json [PROGRESS_FD]: runs one triaxial test in-process and writes
// RUN_DIR/result.json.
// granevo-dem-worker --serve FD: runs job after job sent over the socket FD (a fresh LIGGGHTS
// instance each), until the socket closes.
// Started by run_triaxial's isolated mode; LIGGGHTS may end this process on a deck error,
// which the caller reports as a failed evaluation (and replaces the worker).
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <string>

#include "triaxial_internal.hpp"

int main(int argc, char** argv) {
  if (argc < 2 || (std::strcmp(argv[1], "--serve") == 0 && argc < 3)) {
    std::cerr << "usage: granevo-dem-worker JOB.json [PROGRESS_FD] | granevo-dem-worker --serve FD\n";
    return 2;
  }
  try {
    if (std::strcmp(argv[1], "--serve") == 0) return granevo::dem::detail::worker_serve(std::atoi(argv[2]));
    return granevo::dem::detail::worker_main(argv[1], argc > 2 ? std::atoi(argv[2]) : -1);
  } catch (const std::exception& e) {
    std::cerr << "granevo-dem-worker: " << e.what() << '\n';
    return 3;
  }
}
