// The API's routes on cpp-httplib: each operation's method, path pattern, scope and handler. A request
// whose path matches no route is answered 404, one whose path matches but not with its method 405 with
// Allow, both as JSON errors like every other answer (httplib's own are empty bodies, and 400 for an
// unknown method); a caller without the operation's token 401, before its handler runs.
#pragma once
#include <regex>
#include <string>
#include <vector>

#include "server/api/api_context.h"

namespace envgrid::api {

using Handler = void (*)(ApiContext&, const Request&, Response&);
using UploadHandler = void (*)(ApiContext&, const Request&, Response&, const httplib::ContentReader&);

class RouteTable {
 public:
  RouteTable(httplib::Server& http, ApiContext& api) : http_(http), api_(api) {}
  void get(const std::string& pattern, Scope scope, Handler handler) { on("GET", pattern, scope, handler); }
  void post(const std::string& pattern, Scope scope, Handler handler) { on("POST", pattern, scope, handler); }
  void del(const std::string& pattern, Scope scope, Handler handler) { on("DELETE", pattern, scope, handler); }
  void put(const std::string& pattern, Scope scope, UploadHandler handler);
  // The 404 / 405 check before routing, and JSON bodies for the answers httplib makes itself and for
  // exceptions a handler lets out.
  void install_error_answers();

 private:
  void on(const std::string& method, const std::string& pattern, Scope scope, Handler handler);
  bool refused(const Request& req, Response& res, Scope scope) const;
  httplib::Server::HandlerResponse check_route(const Request& req, Response& res) const;
  struct Route {
    std::string method;
    std::regex pattern;
  };
  httplib::Server& http_;
  ApiContext& api_;
  std::vector<Route> routes_;
};

}  // namespace envgrid::api
