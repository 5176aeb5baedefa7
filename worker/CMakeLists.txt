add_executable(envgrid-worker main.cpp render_command.cpp work_command.cpp)
target_link_libraries(envgrid-worker PRIVATE envgrid_common CLI11::CLI11)
