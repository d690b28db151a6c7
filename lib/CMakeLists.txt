# granevo's library: one static library per module, all behind the umbrella granevo::granevo.
# A module lives in lib/src/<module>/ (its CMakeLists.txt calls granevo_add_module) with its
# public headers in lib/include/granevo/<module>/.

set(GRANEVO_MODULES "" CACHE INTERNAL "")

# granevo_add_module(NAME SOURCES ... [PUBLIC_DEPS ...] [PRIVATE_DEPS ...])
function(granevo_add_module name)
  cmake_parse_arguments(M "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  set(target granevo_${name})
  add_library(${target} STATIC ${M_SOURCES})
  add_library(granevo::${name} ALIAS ${target})
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${name} OUTPUT_NAME granevo_${name})
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/lib/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_compile_features(${target} PUBLIC cxx_std_20)
  target_link_libraries(${target} PUBLIC ${M_PUBLIC_DEPS} PRIVATE ${M_PRIVATE_DEPS})
  set(GRANEVO_MODULES ${GRANEVO_MODULES} ${target} CACHE INTERNAL "")
endfunction()

# Dependency order: a module may use only those above it.
foreach(module geometry io opt dem runs campaign calibration)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/src/${module}/CMakeLists.txt)
    add_subdirectory(src/${module})
  endif()
endforeach()

add_library(granevo INTERFACE)
add_library(granevo::granevo ALIAS granevo)
target_link_libraries(granevo INTERFACE ${GRANEVO_MODULES})
