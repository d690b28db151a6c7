granevo_add_module(calibration
  SOURCES stats.cpp curve.cpp dataset.cpp comparison.cpp locate.cpp effect.cpp preparation.cpp selection.cpp simulator.cpp
          diagnosis.cpp staged_diagnosis.cpp response.cpp expression.cpp effect_fragment.cpp effect_styles.cpp minimiser.cpp
          report.cpp synthetic.cpp
  PUBLIC_DEPS granevo::geometry granevo::io granevo::opt nlohmann_json::nlohmann_json Eigen3::Eigen)
# The LIGGGHTS-backed simulator needs the DEM module (built with GRANEVO_WITH_LIGGGHTS).
if(TARGET granevo_dem)
  target_sources(granevo_calibration PRIVATE liggghts_simulator.cpp)
  target_link_libraries(granevo_calibration PUBLIC granevo::dem granevo::runs)
  target_compile_definitions(granevo_calibration PUBLIC GRANEVO_CALIBRATION_WITH_DEM=1)
endif()
