// Live previews of frames being rendered, as PNG. The last PNG made for each (job, frame, width,
// exposure) is kept while the frame's count of finished tiles stays the same (a done tile is final and
// its result never changes), so browsers following a job share one assembly and encoding per tile that
// comes in. The frames being previewed are kept assembled as their tiles come in: a preview pastes only
// the tiles that arrived since the last one (reading every tile's result each time was most of a large
// frame's preview).
#pragma once
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "common/image/image.h"
#include "server/asset_store.h"
#include "server/job_store.h"

namespace envgrid {

class PreviewCache {
 public:
  PreviewCache(const AssetStore& assets, std::string state_dir, uint64_t max_asset_bytes);
  // The frame so far from its finished `tiles`, `thumbnail` pixels wide (0: the frame's width), with
  // `exposure` stops, as PNG bytes.
  std::string png(const std::string& job_id, int frame, int width, int height, const std::vector<TileRecord>& tiles,
                  int thumbnail, float exposure);
  // An assembled frame's preview: its EXR (stored as `image_digest`), which also counts what the tiles
  // do not (the prepass's samples), not the tiles.
  std::string assembled_png(const std::string& job_id, const std::string& image_digest, int thumbnail, float exposure);

 private:
  struct CachedPng {
    size_t tiles = 0;
    std::string png;
    uint64_t used = 0;
  };
  struct Canvas {
    Image image;
    std::set<std::string> pasted;  // the tile results in it
    uint64_t used = 0;
  };
  static constexpr size_t kPngsKept = 32;
  static constexpr size_t kCanvasBytes = size_t(256) << 20;  // all canvases, the least recently used going first
  Image pixels(const std::string& job_id, int frame, int width, int height, const std::vector<TileRecord>& tiles,
               int thumbnail);
  std::string encode(const std::string& job_id, const Image& image, float exposure) const;

  const AssetStore& assets_;
  std::string state_dir_;
  uint64_t max_asset_bytes_;
  std::mutex mutex_;
  std::map<std::string, CachedPng> pngs_;
  std::map<std::string, Canvas> canvases_;
  uint64_t clock_ = 0;
};

// The frame's finished tiles pasted into one image; with_noise: their sample counts and variances too,
// and the error channel from them (the final EXR's; a preview has no use for them).
Image assemble_tiles(const AssetStore& assets, const std::vector<TileRecord>& tiles, int width, int height,
                     uint64_t max_asset_bytes, bool with_noise = false);

}  // namespace envgrid
