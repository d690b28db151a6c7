add_executable(granevo_cli main.cpp shape_command.cpp bench_command.cpp evolve_command.cpp)
if(GRANEVO_WITH_LIGGGHTS)
  target_sources(granevo_cli PRIVATE triaxial_command.cpp)
  # Model versus measurement (issue 6): compare, diagnose, calibrate.
  target_sources(granevo_cli PRIVATE calibration_cli.cpp compare_command.cpp diagnose_command.cpp calibrate_command.cpp
                                     synthesize_command.cpp machine_command.cpp effects_command.cpp)
  target_compile_definitions(granevo_cli PRIVATE GRANEVO_WITH_DEM=1 GRANEVO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  install(PROGRAMS ${PROJECT_SOURCE_DIR}/scripts/plot_stress_strain.py DESTINATION ${CMAKE_INSTALL_DATADIR}/granevo/scripts)
endif()
set_target_properties(granevo_cli PROPERTIES OUTPUT_NAME granevo RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
find_package(CLI11 REQUIRED)
target_link_libraries(granevo_cli PRIVATE granevo::granevo CLI11::CLI11)
