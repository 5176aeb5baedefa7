// Ctrl-C for long local work (issue 25: SIGINT on `render` was ignored until the frame was done). The
// command's signal handler asks; learning looks before each chunk of paths and throws Interrupted, the
// render skips the buckets it has not started and abandons, row by row, those in flight, so it writes
// what it has. A plain atomic load in the
// loops, nothing per sample. Only `envgrid-worker render` installs the handlers: a farm worker's SIGTERM
// means "finish the task you hold" and never sets this.
#pragma once
#include <stdexcept>

namespace envgrid {

void request_interrupt();  // async-signal-safe
bool interrupt_requested();

struct Interrupted : std::runtime_error {
  Interrupted() : std::runtime_error("interrupted") {}
};

// SIGINT and SIGTERM call request_interrupt; a second one ends the process at once (exit 130).
void install_interrupt_handlers();

}  // namespace envgrid
