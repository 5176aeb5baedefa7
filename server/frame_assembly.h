// A frame's final image: its finished tiles pasted into one OpenEXR with the render's metadata, stored
// as an asset; the frame completes, or fails naming why.
#pragma once
#include <mutex>
#include <string>

#include "server/asset_store.h"
#include "server/job_store.h"

namespace envgrid {

class FrameAssembler {
 public:
  FrameAssembler(JobStore& jobs, AssetStore& assets, std::string state_dir, uint64_t max_asset_bytes);
  // Assembles the frame if it is `assembling` (one assembly at a time); otherwise does nothing.
  void assemble(const std::string& job_id, int frame);

 private:
  JobStore& jobs_;
  AssetStore& assets_;
  std::string state_dir_;
  uint64_t max_asset_bytes_;
  std::mutex mutex_;
};

// The frame's entry in a job's JSON (JobStore::job_json), or null.
const nlohmann::json* frame_entry(const nlohmann::json& job, int frame);

}  // namespace envgrid
