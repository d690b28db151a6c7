granevo_add_module(opt
  SOURCES rng.cpp json_util.cpp options.cpp summary.cpp ledger.cpp cmaes.cpp baselines.cpp optimizer.cpp test_functions.cpp selection.cpp
  PUBLIC_DEPS granevo::geometry Eigen3::Eigen nlohmann_json::nlohmann_json)
