// The assets tag: content-addressed files (scenes, maps, results, grids, images), named by their SHA-256.
// Any last path segment reaches these handlers, so a malformed digest is told so (400), not "no such
// endpoint".
#include <cstring>
#include <fstream>

#include "server/api/handlers.h"

namespace envgrid::api {

namespace {
bool refused_digest(const std::string& d, Response& res) {
  if (is_sha256_hex(d)) return false;
  reply_error(res, 400, "digest: '" + d + "' is not 64 lowercase hex characters");
  return true;
}
}  // namespace

void get_asset(ApiContext& api, const Request& req, Response& res) {
  const std::string d = req.matches[1];
  if (refused_digest(d, res)) return;
  auto size = api.assets.size(d);
  if (!size) return reply_error(res, 404, "asset " + d + " not found");
  api.assets.touch(d);  // wanted now: retention keeps it for another period
  auto file = std::make_shared<std::ifstream>(api.assets.path(d), std::ios::binary);
  res.set_header("ETag", "\"" + d + "\"");
  res.set_header("Cache-Control", "public, max-age=31536000, immutable");
  res.set_content_provider(size_t(*size), "application/octet-stream",
                           [&api, file](size_t offset, size_t length, httplib::DataSink& sink) {
                             std::vector<char> buf(std::min<size_t>(length, 1 << 20));
                             file->seekg(std::streamoff(offset));
                             file->read(buf.data(), std::streamsize(buf.size()));
                             size_t n = size_t(file->gcount());
                             if (n == 0) return false;
                             sink.write(buf.data(), n);
                             api.bytes_served += n;
                             return true;
                           });
}

namespace {
// The answer to a finished upload of `d`.
void reply_put_result(ApiContext& api, const std::string& d, AssetStore::PutResult result, Response& res) {
  switch (result) {
    case AssetStore::PutResult::stored:
      api.storage.ok();
      return reply_json(res, 201, {{"digest", d}, {"size", *api.assets.size(d)}, {"stored", true}});
    case AssetStore::PutResult::already_present:
      api.assets.touch(d);
      return reply_json(res, 200, {{"digest", d}, {"size", *api.assets.size(d)}, {"stored", false}});
    case AssetStore::PutResult::digest_mismatch: return reply_error(res, 422, "body does not hash to " + d);
    case AssetStore::PutResult::too_large:
      return reply_error(res, 413, "asset larger than " + std::to_string(api.cfg.max_asset_bytes) + " bytes");
    case AssetStore::PutResult::no_space: {
      const std::string why = "state folder " + api.cfg.state_dir + " is full (" + api.assets.last_error() + ")";
      api.storage.failed(why);
      return reply_error(res, 507, why);
    }
    default: {
      // A body that ended early is the client's; a failed write is the server's, and logged.
      const std::string why = api.assets.last_error();
      if (why == std::strerror(0)) return reply_error(res, 400, "upload ended before its body was complete");
      api.storage.failed(why);
      return reply_error(res, 500, "storage error: " + why);
    }
  }
}
}  // namespace

void put_asset(ApiContext& api, const Request& req, Response& res, const httplib::ContentReader& reader) {
  const std::string d = req.matches[1];
  if (refused_digest(d, res)) return;
  if (!api.assets.has(d)) {
    const std::string full =
        api.storage.no_room_for(std::strtoull(req.get_header_value("Content-Length").c_str(), nullptr, 10));
    if (!full.empty()) {
      api.storage.failed(full);
      return reply_error(res, 507, full);
    }
  }
  auto result =
      api.assets.put_stream(d, api.cfg.max_asset_bytes, [&](const std::function<bool(const char*, size_t)>& sink) {
        return reader([&](const char* data, size_t len) { return sink(data, len); });
      });
  reply_put_result(api, d, result, res);
}

}  // namespace envgrid::api
