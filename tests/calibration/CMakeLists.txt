granevo_add_tests(calibration
  SOURCES test_stats.cpp test_curve.cpp test_dataset.cpp test_comparison.cpp test_locate.cpp test_effect.cpp test_preparation.cpp
          test_prep_comparison.cpp test_selection.cpp test_diagnosis.cpp test_effect_fragment.cpp test_minimiser.cpp
          test_response.cpp test_staged_diagnosis.cpp
  LIBS granevo::calibration)
# With the DEM module: the built-in effects as the LIGGGHTS simulator applies them (unit), the
# engine runs and the hidden-effect diagnoses ([dem]), the commands.
if(TARGET granevo_dem)
  target_sources(test_calibration PRIVATE test_builtin_effects.cpp test_liggghts_dem.cpp test_calibration_cli.cpp
                                          test_hidden_effects.cpp test_simulator_runs.cpp test_runs_cli.cpp test_prep_dem.cpp
                                          test_effects_command.cpp test_effects_dem.cpp)
endif()
