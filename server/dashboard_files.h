// The dashboard's static files (server/dashboard/), built into envgrid-server by
// server/dashboard/embed.cmake and served at / and /dashboard/NAME.
#pragma once
#include <cstddef>
#include <string>

namespace envgrid {

struct DashboardFile {
  const char* name;
  const char* content_type;
  const unsigned char* data;
  size_t size;
};

// nullptr for a name the dashboard does not have.
const DashboardFile* find_dashboard_file(const std::string& name);

}  // namespace envgrid
