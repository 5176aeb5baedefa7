#include "server/preview_cache.h"

#include <filesystem>

#include "common/farm/tile_result.h"
#include "common/lightgrid/grid_blob.h"

namespace envgrid {

namespace fs = std::filesystem;

namespace {
// Drops the entry of `cache` (values with a `used` stamp) used longest ago.
template <class Map>
void drop_least_recently_used(Map& cache) {
  auto oldest = cache.begin();
  for (auto it = cache.begin(); it != cache.end(); ++it)
    if (it->second.used < oldest->second.used) oldest = it;
  cache.erase(oldest);
}
}  // namespace

Image assemble_tiles(const AssetStore& assets, const std::vector<TileRecord>& tiles, int width, int height,
                     uint64_t max_asset_bytes, bool with_noise) {
  Image img(width, height);
  if (with_noise) img.add_noise_channels();
  for (const auto& t : tiles) {
    TileResult tr = parse_tile(assets.read(t.result, max_asset_bytes), t.result);
    img.paste(tr.rect, tr.rgba, with_noise ? &tr.noise : nullptr);
  }
  error_channel(img);  // nothing without noise channels
  return img;
}

PreviewCache::PreviewCache(const AssetStore& assets, std::string state_dir, uint64_t max_asset_bytes)
    : assets_(assets), state_dir_(std::move(state_dir)), max_asset_bytes_(max_asset_bytes) {}

std::string PreviewCache::png(const std::string& job_id, int frame, int width, int height,
                              const std::vector<TileRecord>& tiles, int thumbnail, float exposure) {
  const std::string key =
      job_id + "#" + std::to_string(frame) + "#" + std::to_string(thumbnail) + "#" + std::to_string(exposure);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = pngs_.find(key);
    if (it != pngs_.end() && it->second.tiles == tiles.size()) {
      it->second.used = ++clock_;
      return it->second.png;
    }
  }
  const std::string png = encode(job_id, pixels(job_id, frame, width, height, tiles, thumbnail), exposure);
  std::lock_guard<std::mutex> lock(mutex_);
  pngs_[key] = {tiles.size(), png, ++clock_};
  while (pngs_.size() > kPngsKept) drop_least_recently_used(pngs_);
  return png;
}

std::string PreviewCache::assembled_png(const std::string& job_id, const std::string& image_digest, int thumbnail,
                                        float exposure) {
  const std::string key = image_digest + "#" + std::to_string(thumbnail) + "#" + std::to_string(exposure);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = pngs_.find(key);
    if (it != pngs_.end()) {
      it->second.used = ++clock_;
      return it->second.png;
    }
  }
  const Image image = read_image(assets_.path(image_digest));
  const std::string png = encode(job_id, thumbnail > 0 ? shrunk_to_width(image, thumbnail) : image, exposure);
  std::lock_guard<std::mutex> lock(mutex_);
  pngs_[key] = {0, png, ++clock_};
  while (pngs_.size() > kPngsKept) drop_least_recently_used(pngs_);
  return png;
}

Image PreviewCache::pixels(const std::string& job_id, int frame, int width, int height,
                           const std::vector<TileRecord>& tiles, int thumbnail) {
  const size_t bytes = size_t(width) * height * 4 * sizeof(float);
  if (bytes > kCanvasBytes) {  // too large to keep: assembled for this preview alone
    Image img = assemble_tiles(assets_, tiles, width, height, max_asset_bytes_);
    return thumbnail > 0 ? shrunk_to_width(img, thumbnail) : img;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  Canvas& c = canvases_[job_id + "#" + std::to_string(frame)];
  if (c.image.width != width || c.image.height != height) c = Canvas{Image(width, height), {}, 0};
  for (const auto& t : tiles) {
    if (c.pasted.count(t.result)) continue;
    TileResult tr = parse_tile(assets_.read(t.result, max_asset_bytes_), t.result);
    c.image.paste(tr.rect, tr.rgba);
    c.pasted.insert(t.result);
  }
  c.used = ++clock_;
  Image out = thumbnail > 0 ? shrunk_to_width(c.image, thumbnail) : c.image;
  auto canvas_bytes = [&] {
    size_t total = 0;
    for (const auto& [key, canvas] : canvases_) total += canvas.image.rgba.size() * sizeof(float);
    return total;
  };
  // The one just used is the most recent: it is never the one dropped.
  while (canvas_bytes() > kCanvasBytes && canvases_.size() > 1) drop_least_recently_used(canvases_);
  return out;
}

std::string PreviewCache::encode(const std::string& job_id, const Image& image, float exposure) const {
  // The scratch folder (first made by an assembly): a preview before any frame is assembled needs it
  // too (it answered 500 until the first frame completed).
  fs::create_directories(fs::path(state_dir_) / "tmp");
  std::string path = (fs::path(state_dir_) / "tmp" / (job_id + "-" + random_hex(4) + ".png")).string();
  write_preview_png(path, image, exposure, 1);
  auto bytes = read_file_bytes(path);
  fs::remove(path);
  return std::string(bytes.begin(), bytes.end());
}

}  // namespace envgrid
