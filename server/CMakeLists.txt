add_executable(envgrid-server main.cpp asset_store.cpp sqlite_db.cpp job_store.cpp http_api.cpp submit.cpp
  healthcheck.cpp ${CMAKE_SOURCE_DIR}/worker/render_command.cpp)
target_include_directories(envgrid-server PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(envgrid-server PRIVATE envgrid_common CLI11::CLI11 SQLite::SQLite3 PkgConfig::HTTPLIB)
