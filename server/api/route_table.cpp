#include "server/api/route_table.h"

#include <cstring>

#include "common/util/log.h"

namespace envgrid::api {

namespace {
// The reason phrase of the statuses httplib answers by itself.
std::string status_text(int status) {
  switch (status) {
    case 400: return "bad request: the HTTP request could not be parsed";
    case 408: return "request timeout: the client sent nothing for the read timeout";
    case 413: return "payload too large";
    case 414: return "URI too long";
    case 416: return "range not satisfiable";
    case 431: return "request header fields too large";
    default: return "HTTP status " + std::to_string(status);
  }
}
}  // namespace

bool RouteTable::refused(const Request& req, Response& res, Scope scope) const {
  if (api_.authorized(req, scope)) return false;
  reply_error(res, 401, req.has_header("Authorization") ? "invalid token for this endpoint" : "missing bearer token");
  return true;
}

void RouteTable::on(const std::string& method, const std::string& pattern, Scope scope, Handler handler) {
  routes_.push_back({method, std::regex(pattern)});
  auto guarded = [this, scope, handler](const Request& req, Response& res) {
    if (!refused(req, res, scope)) handler(api_, req, res);
  };
  if (method == "GET") http_.Get(pattern, guarded);
  else if (method == "POST") http_.Post(pattern, guarded);
  else if (method == "DELETE") http_.Delete(pattern, guarded);
  else throw std::logic_error("route method " + method);
}

void RouteTable::put(const std::string& pattern, Scope scope, UploadHandler handler) {
  routes_.push_back({"PUT", std::regex(pattern)});
  http_.Put(pattern, [this, scope, handler](const Request& req, Response& res, const httplib::ContentReader& reader) {
    if (!refused(req, res, scope)) handler(api_, req, res, reader);
  });
}

httplib::Server::HandlerResponse RouteTable::check_route(const Request& req, Response& res) const {
  std::set<std::string> allowed;
  for (const Route& r : routes_)
    if (std::regex_match(req.path, r.pattern)) {
      allowed.insert(r.method);
      if (r.method == "GET") allowed.insert("HEAD");
    }
  if (allowed.count(req.method)) return httplib::Server::HandlerResponse::Unhandled;
  if (allowed.empty()) reply_error(res, 404, "no such endpoint: " + req.path + " (proto/openapi.yaml lists them)");
  else reply_method_not_allowed(res, "method " + req.method + " not allowed on " + req.path, allowed);
  return httplib::Server::HandlerResponse::Handled;
}

void RouteTable::install_error_answers() {
  http_.set_pre_routing_handler([this](const Request& req, Response& res) { return check_route(req, res); });
  http_.set_error_handler(httplib::Server::HandlerWithResponse([this](const Request& req, Response& res) {
    if (!res.body.empty() || res.content_length_ > 0) return httplib::Server::HandlerResponse::Unhandled;
    // A method httplib does not parse (QUERY, anything new) is refused as 400 before the path is read: it
    // is a method this API does not have, so 405, with the methods the server has at all as Allow.
    static const std::set<std::string> parsed = {"GET",     "HEAD",    "POST",  "PUT",   "DELETE",
                                                 "CONNECT", "OPTIONS", "TRACE", "PATCH", "PRI"};
    if (res.status == 400 && !req.method.empty() && !parsed.count(req.method)) {
      std::set<std::string> methods = {"HEAD"};
      for (const Route& r : routes_) methods.insert(r.method);
      reply_method_not_allowed(res, "method " + req.method + " is not one this API has", methods);
      return httplib::Server::HandlerResponse::Handled;
    }
    reply_error(res, res.status, status_text(res.status));
    return httplib::Server::HandlerResponse::Handled;
  }));
  http_.set_exception_handler([this](const Request&, Response& res, std::exception_ptr ep) {
    try {
      std::rethrow_exception(ep);
    } catch (const std::exception& e) {
      // SQLite's SQLITE_FULL: the database could not commit for want of space; nothing was acknowledged.
      if (std::strstr(e.what(), "database or disk is full")) {
        api_.storage.failed(e.what());
        return reply_error(res, 507, std::string("state folder full: ") + e.what());
      }
      log_error("request failed", {{"error", e.what()}});
      reply_error(res, 500, e.what());
    } catch (...) {
      reply_error(res, 500, "internal error");
    }
  });
}

}  // namespace envgrid::api
