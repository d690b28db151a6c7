# Campaigns evaluate through the run service's scheduler core (granevo::runs: serial or MPI;
# mpi.cpp here adapts it to the campaign's BatchEvaluator and does not see mpi.h).
set(sources evaluation.cpp config.cpp campaign.cpp report.cpp fitness.cpp dem_fitness.cpp)
if(GRANEVO_WITH_MPI)
  list(APPEND sources mpi.cpp)
endif()
granevo_add_module(campaign
  SOURCES ${sources}
  PUBLIC_DEPS granevo::geometry granevo::io granevo::opt granevo::runs nlohmann_json::nlohmann_json)
if(TARGET granevo_dem)
  target_link_libraries(granevo_campaign PUBLIC granevo::dem)
  target_compile_definitions(granevo_campaign PRIVATE GRANEVO_CAMPAIGN_WITH_DEM=1)
endif()
