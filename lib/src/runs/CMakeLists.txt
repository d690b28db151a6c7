# The run service: the scheduler core (serial, threads, MPI), the ledger of finished runs,
# progress, and - with the DEM module - triaxial jobs and their cost model. mpi.cpp is the
# only file of granevo's batch evaluation that sees mpi.h.
set(sources scheduler.cpp ledger.cpp progress.cpp run_service.cpp)
set(private_deps)
if(GRANEVO_WITH_MPI)
  list(APPEND sources mpi.cpp)
  list(APPEND private_deps MPI::MPI_CXX)
endif()
if(TARGET granevo_dem)
  list(APPEND sources triaxial_job.cpp cost_model.cpp)
endif()
granevo_add_module(runs
  SOURCES ${sources}
  PUBLIC_DEPS granevo::io nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE_DEPS ${private_deps})
target_compile_definitions(granevo_runs PRIVATE OMPI_SKIP_MPICXX)
if(TARGET granevo_dem)
  target_link_libraries(granevo_runs PUBLIC granevo::dem)
  target_compile_definitions(granevo_runs PUBLIC GRANEVO_RUNS_WITH_DEM=1)
endif()
