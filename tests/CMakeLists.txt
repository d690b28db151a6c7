# Catch2 2.13 test executables, one per module; every TEST_CASE becomes a ctest test labelled
# with its module and its cost class: unit (milliseconds; every test not tagged [dem] or
# [mpi]), dem (runs LIGGGHTS on a small packing), mpi (runs under mpirun).
find_package(Catch2 2.13 REQUIRED)
include(Catch)

add_library(granevo_catch_main OBJECT catch_main.cpp)
target_link_libraries(granevo_catch_main PUBLIC Catch2::Catch2)

set(GRANEVO_TEST_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/data)
set(GRANEVO_CLI $<TARGET_FILE:granevo_cli>)

# granevo_add_tests(NAME SOURCES ... LIBS ...)
function(granevo_add_tests name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(test_${name} ${T_SOURCES})
  target_link_libraries(test_${name} PRIVATE granevo_catch_main ${T_LIBS})
  target_include_directories(test_${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
  target_compile_definitions(test_${name} PRIVATE
    GRANEVO_SOURCE_DIR="${PROJECT_SOURCE_DIR}" GRANEVO_BINARY_DIR="${PROJECT_BINARY_DIR}"
    GRANEVO_CLI_PATH="$<TARGET_FILE:granevo_cli>")
  add_dependencies(test_${name} granevo_cli)
  # One discovery per cost class, so `ctest -L unit` runs the fast ones only.
  foreach(class unit dem mpi)
    if(class STREQUAL "unit")
      set(spec "~[dem]~[mpi]~[known-failing]")
    elseif(class STREQUAL "dem")
      set(spec "[dem]~[mpi]~[known-failing]")
    else()
      set(spec "[mpi]~[known-failing]")
    endif()
    # [known-failing]: a test of a defect that is open (its comment and the docs say which);
    # run it by name, e.g. build/tests/calibration/test_calibration "[known-failing]".
    catch_discover_tests(test_${name} TEST_SPEC "${spec}" TEST_PREFIX "${name}: "
                         WORKING_DIRECTORY ${PROJECT_BINARY_DIR}
                         PROPERTIES LABELS ${class} TIMEOUT 1800)
  endforeach()
endfunction()

foreach(module geometry io opt dem runs campaign calibration driver packaging)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
