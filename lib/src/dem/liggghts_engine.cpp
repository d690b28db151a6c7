// The only translation unit that includes LIGGGHTS' library.h (and with it mpi.h).
#include <library.h>
#include <mpi.h>

#include <cstdlib>
#if defined(__GLIBC__)
#include <malloc.h>
#endif
#include <fstream>
#include <stdexcept>
#include <vector>

#include "granevo/dem/engine.hpp"

namespace granevo::dem {

namespace {

void finalize_mpi_at_exit() {
  int finalized = 0;
  MPI_Finalized(&finalized);
  if (!finalized) MPI_Finalize();
}

// LIGGGHTS needs MPI; a serial program that never initialised it gets a singleton here, and
// finalises it at exit (unless LIGGGHTS already did so on an error).
void ensure_mpi() {
  int initialized = 0;
  MPI_Initialized(&initialized);
  if (initialized) return;
  int provided = 0;
  MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
  std::atexit(finalize_mpi_at_exit);
}

class LiggghtsEngine final : public Engine {
public:
  explicit LiggghtsEngine(const EngineOptions& o) : log_(o.log_path) {
    ensure_mpi();
    MPI_Comm comm = o.communicator ? *static_cast<const MPI_Comm*>(o.communicator) : MPI_COMM_SELF;
    std::string log = log_.string();
    // "-screen none" crashes when a mesh file is read (fprintf to NULL): use /dev/null.
    std::vector<std::string> args{"liggghts", "-screen", "/dev/null", "-log", log};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    lammps_open(static_cast<int>(argv.size()), argv.data(), comm, &lmp_);
    if (!lmp_) throw std::runtime_error("LIGGGHTS could not be opened (log " + log + ")");
  }
  ~LiggghtsEngine() override {
    if (lmp_) lammps_close(lmp_);
#if defined(__GLIBC__)
    // LIGGGHTS frees most of an instance's memory at close, but glibc keeps it mapped: ten
    // instances in a row grew the process by ~250 MB until handed back here (then ~50 kB
    // per instance stays).
    malloc_trim(0);
#endif
  }
  LiggghtsEngine(const LiggghtsEngine&) = delete;
  LiggghtsEngine& operator=(const LiggghtsEngine&) = delete;

  void command(const std::string& line) override {
    std::string copy = line;
    lammps_command(lmp_, copy.data());
  }

  std::optional<double> fix_vector(const std::string& id, int index) override {
    std::string name = id;
    void* p = lammps_extract_fix(lmp_, name.data(), 0, 1, index, 0);
    if (!p) return std::nullopt;
    const double v = *static_cast<double*>(p);
    lammps_free(p);
    return v;
  }

  std::optional<double> compute_scalar(const std::string& id) override {
    std::string name = id;
    void* p = lammps_extract_compute(lmp_, name.data(), 0, 0);
    if (!p) return std::nullopt;
    return *static_cast<double*>(p);  // owned by the compute
  }

  std::optional<double> variable(const std::string& name) override {
    std::string n = name;
    void* p = lammps_extract_variable(lmp_, n.data(), nullptr);
    if (!p) return std::nullopt;
    const double v = *static_cast<double*>(p);
    lammps_free(p);
    return v;
  }

  long long atom_count() override { return lammps_get_natoms(lmp_); }

  std::vector<double> atom_radii() override {
    std::string nlocal_name = "nlocal", radius_name = "radius";
    const int* nlocal = static_cast<int*>(lammps_extract_global(lmp_, nlocal_name.data()));
    const double* radius = static_cast<double*>(lammps_extract_atom(lmp_, radius_name.data()));
    if (!nlocal || !radius) return {};
    return std::vector<double>(radius, radius + *nlocal);
  }

  const std::filesystem::path& log_path() const override { return log_; }

private:
  std::filesystem::path log_;
  void* lmp_ = nullptr;
};

}  // namespace

std::unique_ptr<Engine> open_liggghts(const EngineOptions& options) { return std::make_unique<LiggghtsEngine>(options); }

void initialize_engine_runtime() { ensure_mpi(); }

std::string engine_error_from_log(const std::filesystem::path& log_path) {
  std::ifstream in(log_path);
  std::string line, next;
  while (std::getline(in, line)) {
    if (line.rfind("ERROR", 0) == 0) {
      // Some LIGGGHTS messages continue on the next line (e.g. the offending command).
      if (std::getline(in, next) && !next.empty() && next.rfind("ERROR", 0) != 0 && next.rfind("Last command", 0) == 0)
        line += " (" + next + ")";
      return line;
    }
  }
  return "";
}

}  // namespace granevo::dem
