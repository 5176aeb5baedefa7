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

add_executable(envgrid-server main.cpp asset_store.cpp sqlite_db.cpp job_store.cpp http_api.cpp event_feed.cpp submit.cpp admin_command.cpp
  ${dashboard_cpp} healthcheck.cpp ${CMAKE_SOURCE_DIR}/worker/render_command.cpp)
target_include_directories(envgrid-server PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(envgrid-server PRIVATE envgrid_common CLI11::CLI11 SQLite::SQLite3 PkgConfig::HTTPLIB)
