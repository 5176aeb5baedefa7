# The dashboard's files become bytes inside the binary (server/dashboard/embed.cmake).
# The HTTP contract ships too, served at /v1/openapi.yaml.
set(dashboard_files index.html app.js style.css openapi.yaml=${CMAKE_SOURCE_DIR}/proto/openapi.yaml)
set(dashboard_cpp ${CMAKE_CURRENT_BINARY_DIR}/dashboard_files.cpp)
set(dashboard_paths ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/index.html ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/app.js
  ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/style.css ${CMAKE_SOURCE_DIR}/proto/openapi.yaml)
add_custom_command(OUTPUT ${dashboard_cpp}
  COMMAND ${CMAKE_COMMAND} -DOUT=${dashboard_cpp} -DDIR=${CMAKE_CURRENT_SOURCE_DIR}/dashboard
          "-DFILES=${dashboard_files}" -P ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/embed.cmake
  DEPENDS ${dashboard_paths} ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/embed.cmake
  COMMENT "Embedding the dashboard" VERBATIM)

# The farm's store (jobs, frames, tasks, workers in SQLite): a library of its own, for its unit tests.
add_library(envgrid_farm_store STATIC sqlite_db.cpp farm_states.cpp farm_transitions.cpp job_store.cpp
  estimate_series.cpp)
target_include_directories(envgrid_farm_store PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(envgrid_farm_store PUBLIC envgrid_common SQLite::SQLite3)

# The HTTP API: the server (http_api.cpp, its route table), one handler file per OpenAPI tag (api/), and
# what the handlers use (storage health, previews, frame assembly, job admission, result checks).
set(api_sources http_api.cpp api/api_context.cpp api/route_table.cpp api/health.cpp api/dashboard.cpp
  api/assets.cpp api/jobs.cpp api/workers.cpp storage_health.cpp preview_cache.cpp frame_assembly.cpp
  job_admission.cpp result_validation.cpp state_dir_lock.cpp)
add_executable(envgrid-server main.cpp asset_store.cpp ${api_sources} event_feed.cpp submit.cpp admin_command.cpp
  ${dashboard_cpp} healthcheck.cpp ${CMAKE_SOURCE_DIR}/worker/render_command.cpp)
target_include_directories(envgrid-server PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(envgrid-server PRIVATE envgrid_farm_store envgrid_common CLI11::CLI11 PkgConfig::HTTPLIB)
# cpp-httplib's listen backlog is 5: 1,000 workers connecting at once overflowed it and had connections
# reset (tests/bench/farm_load.py). The kernel caps it at net.core.somaxconn (4096 on Debian 12).
target_compile_definitions(envgrid-server PRIVATE CPPHTTPLIB_LISTEN_BACKLOG=1024)
