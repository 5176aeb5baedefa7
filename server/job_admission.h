// What a submitted job must pass before it is stored: its bundle complete and closed, and the grid key
// of each frame (the learning inputs that decide whether a cached or an earlier frame's grid serves it).
#pragma once
#include <string>
#include <vector>

#include "common/farm/frame_params.h"
#include "server/asset_store.h"

namespace envgrid {

struct BundleLimits {
  uint64_t max_asset_bytes = 0, max_data_uri_bytes = 0;
};

// Empty when every file is uploaded and every URI of the main file is inside the bundle; else why not,
// naming the file.
std::string check_bundle(const JobRequest& r, const AssetStore& assets, const BundleLimits& limits);

// The request's learning inputs, hashed.
std::string grid_key(const JobRequest& r);

// One grid key per frame of the job: the request's learning inputs and, for an animated scene, the
// frame's pose (SceneAnimation::pose_digest), so that frames where nothing moved share one learning.
// The animation is read from the bundle laid out in a scratch folder under `state_dir` (hard links into
// the assets). Throws when the scene's animation is refused.
std::vector<std::string> frame_grid_keys(const JobRequest& r, const AssetStore& assets, const std::string& state_dir);

}  // namespace envgrid
