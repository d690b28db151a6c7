# The pagmo2 side of the standard-function comparison (docs/optimizer.md). Built by
# scripts/bench/opt/functions.py into build/bench-pagmo; not part of granevo's build, so pagmo
# never becomes a dependency of the library.
cmake_minimum_required(VERSION 3.19)
project(granevo_bench_pagmo LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
find_package(Pagmo REQUIRED)
find_package(nlohmann_json 3.9 REQUIRED)
add_executable(pagmo_cmaes ../pagmo_cmaes.cpp)
target_link_libraries(pagmo_cmaes PRIVATE Pagmo::pagmo nlohmann_json::nlohmann_json)
