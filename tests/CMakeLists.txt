find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB ENVGRID_UNIT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*.cpp)
add_executable(envgrid-unit-tests ${ENVGRID_UNIT_TESTS})
target_include_directories(envgrid-unit-tests PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(envgrid-unit-tests PRIVATE envgrid_common GTest::gtest GTest::gtest_main)
target_compile_definitions(envgrid-unit-tests PRIVATE ENVGRID_WORKER_BIN="$<TARGET_FILE:envgrid-worker>"
  ENVGRID_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(envgrid-unit-tests envgrid-worker)
gtest_discover_tests(envgrid-unit-tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# Benchmarks: built, never run by ctest.
add_executable(envgrid-bench-core bench/bench_core.cpp)
target_link_libraries(envgrid-bench-core PRIVATE envgrid_common CLI11::CLI11)
target_compile_definitions(envgrid-bench-core PRIVATE ENVGRID_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_executable(envgrid-bench bench/bench_speed_error.cpp)
target_link_libraries(envgrid-bench PRIVATE envgrid_common CLI11::CLI11)
target_compile_definitions(envgrid-bench PRIVATE ENVGRID_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
