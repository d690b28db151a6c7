granevo_add_tests(runs SOURCES test_scheduler.cpp test_run_service.cpp LIBS granevo::runs)
if(TARGET granevo_dem)
  target_sources(test_runs PRIVATE test_cost_model.cpp)
endif()
