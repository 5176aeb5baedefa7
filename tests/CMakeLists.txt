find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB ENVGRID_UNIT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*.cpp)
# The dashboard feed is plain code of the server's, and the render command's CLI the worker's, tested here too.
add_executable(envgrid-unit-tests ${ENVGRID_UNIT_TESTS} ${CMAKE_SOURCE_DIR}/server/event_feed.cpp
  ${CMAKE_SOURCE_DIR}/worker/render_command.cpp)
target_include_directories(envgrid-unit-tests PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(envgrid-unit-tests PRIVATE envgrid_farm_store envgrid_common CLI11::CLI11 GTest::gtest GTest::gtest_main)
target_compile_definitions(envgrid-unit-tests PRIVATE ENVGRID_WORKER_BIN="$<TARGET_FILE:envgrid-worker>"
  ENVGRID_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(envgrid-unit-tests envgrid-worker)
gtest_discover_tests(envgrid-unit-tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# Benchmarks: built, never run by ctest.
add_executable(envgrid-bench-core bench/bench_core.cpp)
target_link_libraries(envgrid-bench-core PRIVATE envgrid_common CLI11::CLI11)
target_compile_definitions(envgrid-bench-core PRIVATE ENVGRID_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_executable(envgrid-bench-rooms bench/make_rooms.cpp)
target_link_libraries(envgrid-bench-rooms PRIVATE envgrid_common CLI11::CLI11)
add_executable(envgrid-bench bench/bench_speed_error.cpp)
target_link_libraries(envgrid-bench PRIVATE envgrid_common CLI11::CLI11)
target_compile_definitions(envgrid-bench PRIVATE ENVGRID_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

# Deployment files checked where this machine can: the systemd units (skipped without systemd-analyze) and
# the Kubernetes manifests (skipped without kubernetes-validate, which .ci/run installs from PyPI).
add_test(NAME Deploy.systemd_units_verify COMMAND ${CMAKE_SOURCE_DIR}/deploy/systemd/verify.sh ${CMAKE_BINARY_DIR}/bin)
set_tests_properties(Deploy.systemd_units_verify PROPERTIES SKIP_RETURN_CODE 77)
add_test(NAME Deploy.kubernetes_manifests_validate COMMAND ${CMAKE_SOURCE_DIR}/deploy/kubernetes/validate.sh)
set_tests_properties(Deploy.kubernetes_manifests_validate PROPERTIES SKIP_RETURN_CODE 77)
# The container image's runtime stage in a debootstrapped Debian 12 (needs root and deb.debian.org, else
# skipped): its packages, user, binaries, health check and a render (deploy/container/check_debootstrap.sh).
add_test(NAME Deploy.container_debootstrap_check
         COMMAND ${CMAKE_SOURCE_DIR}/deploy/container/check_debootstrap.sh ${CMAKE_BINARY_DIR}/bin)
set_tests_properties(Deploy.container_debootstrap_check PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900)

# Integration tests of the render service: real server and worker processes on loopback.
find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
  foreach(t two_workers_bit_identical_to_local_render lightcache_job_bit_identical_to_local_render
            worker_killed_mid_tile server_killed_and_restarted scale_down_two_of_three_workers
            requeue_failed_tiles_completes_the_job
            requeue_failed_learning_and_gridless_frames admin_cli_lists_and_acts
            uploads_auth_and_hostile_scene duplicate_and_late_results_change_nothing
            failing_task_fails_the_job_with_the_workers_messages assembled_exr_names_the_ignored_extensions
            queue_depth_storage_metrics_and_access_log drain_and_sigterm_lose_no_work
            frame_range_bit_identical_to_local_frames static_range_learns_once worker_killed_mid_range
            failed_frame_fails_alone stalled_connections_do_not_starve_the_server
            full_state_disk_507_not_ready_bounded_submit_nothing_lost retention_deletes_exactly_what_it_should
            api_json_fuzzed_over_http api_conforms_to_openapi behind_nginx_tls_and_cache dashboard_in_a_browser
            time_limit_fits_spp_or_refuses_by_name output_paths_checked_before_any_work
            second_server_on_a_state_folder_is_refused server_sigterm_mid_job_drains_then_resumes
            render_interrupted_writes_a_partial_image server_memory_bounded_under_concurrent_jobs
            python_client_covers_the_contract python_client_submits_waits_and_downloads
            python_client_errors_carry_the_servers_message)
    add_test(NAME Farm.${t} COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/integration/test_farm.py
             ${CMAKE_BINARY_DIR}/bin FarmTest.test_${t})
    set_tests_properties(Farm.${t} PROPERTIES TIMEOUT 600 SKIP_RETURN_CODE 77)
  endforeach()
endif()

# libFuzzer targets (clang): cmake -DCMAKE_CXX_COMPILER=clang++ -DENVGRID_FUZZ=ON; run by deploy/fuzz.sh.
if(ENVGRID_FUZZ)
  set(ENVGRID_FUZZ_NAMES grid_blob tile_result job_request gltf learn_part)
  list(LENGTH ENVGRID_FUZZ_NAMES n)
  foreach(i RANGE 1 ${n})
    math(EXPR k "${i} - 1")
    list(GET ENVGRID_FUZZ_NAMES ${k} name)
    add_executable(fuzz-${name} fuzz/fuzz_targets.cpp)
    target_compile_definitions(fuzz-${name} PRIVATE ENVGRID_FUZZ_TARGET=${i} ENVGRID_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
    target_compile_options(fuzz-${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(fuzz-${name} PRIVATE -fsanitize=fuzzer)
    target_link_libraries(fuzz-${name} PRIVATE envgrid_common)
  endforeach()
endif()
