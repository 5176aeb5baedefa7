#include "common/farm/http_client.h"

#include <curl/curl.h>

#include <chrono>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <thread>

namespace envgrid {

void sleep_seconds(double s) { std::this_thread::sleep_for(std::chrono::duration<double>(s)); }
double monotonic_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

namespace {
size_t collect(char* data, size_t size, size_t n, void* user) {
  static_cast<std::string*>(user)->append(data, size * n);
  return size * n;
}
struct CurlGlobal {
  CurlGlobal() { curl_global_init(CURL_GLOBAL_DEFAULT); }
};
}  // namespace

HttpClient::HttpClient(std::string base_url, std::string token, std::string ca_file)
    : base_(std::move(base_url)), token_(std::move(token)), ca_file_(std::move(ca_file)) {
  static CurlGlobal init;
  while (!base_.empty() && base_.back() == '/') base_.pop_back();
}

HttpResponse HttpClient::request(const std::string& method, const std::string& path, const void* body, size_t size,
                                 const char* content_type) const {
  HttpResponse r;
  CURL* c = curl_easy_init();
  if (!c) {
    r.error = "curl_easy_init failed";
    return r;
  }
  std::string url = base_ + path;
  curl_slist* headers = nullptr;
  std::string auth = "Authorization: Bearer " + token_;
  headers = curl_slist_append(headers, auth.c_str());
  if (content_type) headers = curl_slist_append(headers, (std::string("Content-Type: ") + content_type).c_str());
  headers = curl_slist_append(headers, "Expect:");
  curl_easy_setopt(c, CURLOPT_URL, url.c_str());
  curl_easy_setopt(c, CURLOPT_HTTPHEADER, headers);
  curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, collect);
  curl_easy_setopt(c, CURLOPT_WRITEDATA, &r.body);
  curl_easy_setopt(c, CURLOPT_NOSIGNAL, 1L);
  curl_easy_setopt(c, CURLOPT_CONNECTTIMEOUT, 5L);
  curl_easy_setopt(c, CURLOPT_TIMEOUT, 600L);
  if (!ca_file_.empty()) curl_easy_setopt(c, CURLOPT_CAINFO, ca_file_.c_str());
  if (method == "HEAD") {
    curl_easy_setopt(c, CURLOPT_NOBODY, 1L);
  } else if (method != "GET") {
    curl_easy_setopt(c, CURLOPT_CUSTOMREQUEST, method.c_str());
    curl_easy_setopt(c, CURLOPT_POSTFIELDS, body ? body : "");
    curl_easy_setopt(c, CURLOPT_POSTFIELDSIZE_LARGE, curl_off_t(size));
  }
  if (timeout_ms_ > 0) {  // set last: it replaces the defaults above
    curl_easy_setopt(c, CURLOPT_TIMEOUT_MS, timeout_ms_);
    curl_easy_setopt(c, CURLOPT_CONNECTTIMEOUT_MS, std::min(timeout_ms_, 5000L));
  }
  CURLcode rc = curl_easy_perform(c);
  if (rc == CURLE_OK) {
    curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, &r.status);
  } else {
    r.error = curl_easy_strerror(rc);
    switch (rc) {
      case CURLE_PEER_FAILED_VERIFICATION:
      case CURLE_SSL_CACERT_BADFILE:
      case CURLE_SSL_CERTPROBLEM:
      case CURLE_UNSUPPORTED_PROTOCOL:
      case CURLE_URL_MALFORMAT:
        r.permanent = true;
        r.error +=
            " (" + url + (ca_file_.empty() ? "; a farm's own CA needs --ca-file" : "; --ca-file " + ca_file_) + ")";
        break;
      default: break;
    }
  }
  curl_slist_free_all(headers);
  curl_easy_cleanup(c);
  return r;
}

HttpResponse HttpClient::get(const std::string& path) const { return request("GET", path, nullptr, 0, nullptr); }
HttpResponse HttpClient::head(const std::string& path) const { return request("HEAD", path, nullptr, 0, nullptr); }
HttpResponse HttpClient::post_json(const std::string& path, const std::string& json) const {
  return request("POST", path, json.data(), json.size(), "application/json");
}
HttpResponse HttpClient::put_bytes(const std::string& path, const void* data, size_t size) const {
  return request("PUT", path, data, size, "application/octet-stream");
}
HttpResponse HttpClient::del(const std::string& path) const { return request("DELETE", path, nullptr, 0, nullptr); }

std::string read_token_file(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error(path + ": cannot read the token file");
  std::string t;
  std::getline(f, t);
  if (t.empty()) throw std::runtime_error(path + ": token file is empty");
  return t;
}

std::string server_message(const HttpResponse& r) {
  const auto e = nlohmann::json::parse(r.body, nullptr, false);
  if (!e.is_discarded() && e.is_object() && e.contains("error") && e["error"].is_string())
    return e["error"].get<std::string>();
  return r.body;
}

}  // namespace envgrid
