#include "server/result_validation.h"

#include "common/farm/tile_result.h"
#include "common/lightgrid/grid_blob.h"
#include "common/lightgrid/learn_part_blob.h"

namespace envgrid {

namespace {

std::string rect_text(const PixelRect& r) {
  std::string out = "[";
  out.append(std::to_string(r.x0)).append(",").append(std::to_string(r.y0)).append(")-(");
  return out.append(std::to_string(r.x1)).append(",").append(std::to_string(r.y1)).append(")");
}

std::string check_tile(const std::vector<uint8_t>& bytes, const JobRequest& r, const PixelRect& rect,
                       const std::string& digest) {
  TileResult t = parse_tile(bytes, "result " + digest);
  if (t.rect.x0 != rect.x0 || t.rect.y0 != rect.y0 || t.rect.x1 != rect.x1 || t.rect.y1 != rect.y1)
    return "tile result " + digest + " covers pixels " + rect_text(t.rect) + ", the task " + rect_text(rect);
  if (t.frame_width != r.frame.width || t.frame_height != r.frame.height || t.spp != r.frame.spp ||
      t.seed != r.frame.seed)
    return "tile result " + digest + " was rendered for other frame parameters (width, height, spp or seed)";
  return "";
}

// The provenance is checked where the scene and map are loaded: by the merge.
std::string check_learn_part(const std::vector<uint8_t>& bytes, const JobRequest& r, const PathRange& paths,
                             const std::string& digest) {
  LearnPartInfo info = inspect_learn_part(bytes, "result " + digest);
  if (info.path_begin != paths.begin || info.path_end != paths.end || info.total_paths != r.frame.learn_paths)
    return "learning part " + digest + " covers paths [" + std::to_string(info.path_begin) + ", " +
           std::to_string(info.path_end) + ") of " + std::to_string(info.total_paths) + ", the task [" +
           std::to_string(paths.begin) + ", " + std::to_string(paths.end) + ") of " +
           std::to_string(r.frame.learn_paths);
  if (info.cells != uint64_t(r.frame.grid_x) * uint64_t(r.frame.grid_y) ||
      info.tiles != uint64_t(r.frame.tiles_u) * uint64_t(r.frame.tiles_v))
    return "learning part " + digest + " has other grid or tile counts than the job";
  return "";
}

std::string check_grid(const std::vector<uint8_t>& bytes, const JobRequest& r, const std::string& digest) {
  GridProvenance p;
  parse_grid_blob(bytes, &p, "result " + digest);
  if (p.grid.x != r.frame.grid_x || p.grid.y != r.frame.grid_y || p.tiles_u != r.frame.tiles_u ||
      p.tiles_v != r.frame.tiles_v || p.image_width != r.frame.width || p.image_height != r.frame.height ||
      p.learn_max_depth != r.frame.max_depth || p.gi_auto != (r.frame.gi == "auto") ||
      (!p.gi_auto && gi_name(p.gi) != r.frame.gi))
    return "light-grid blob " + digest + " was learned for other parameters (grid, tiles, image size, max depth or gi)";
  return "";
}

}  // namespace

std::string validate_result(const AssetStore& assets, uint64_t max_asset_bytes, TaskKind kind,
                            const nlohmann::json& request, const PixelRect& rect, const PathRange& paths,
                            const std::string& digest) {
  if (!assets.has(digest)) return "result " + digest + " has not been uploaded";
  try {
    const JobRequest r = job_request_from_json(request);
    const auto bytes = assets.read(digest, max_asset_bytes);
    switch (kind) {
      case TaskKind::tile: return check_tile(bytes, r, rect, digest);
      case TaskKind::learn_part: return check_learn_part(bytes, r, paths, digest);
      case TaskKind::learn: return check_grid(bytes, r, digest);
    }
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

}  // namespace envgrid
