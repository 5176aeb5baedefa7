// `envgrid-server submit`: upload a scene bundle and a map (only what the server lacks), submit a job,
// show its progress, download the assembled EXR. Rides out a server restart by retrying.
#pragma once
#include <string>

#include "worker/render_command.h"

namespace envgrid {

struct SubmitOptions {
  std::string server = "http://127.0.0.1:8420", token_file;
  std::string ca_file;   // trusted CA certificates (PEM) for an https:// server; empty = the system's
  RenderOptions render;  // scene, env, output and the render options of `envgrid-worker render`
  int priority = 0;
  bool no_wait = false;
};

void add_submit_options(CLI::App& cmd, SubmitOptions& o);
int run_submit(const SubmitOptions& o);

}  // namespace envgrid
