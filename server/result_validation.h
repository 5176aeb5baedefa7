// A worker's result checked against the task it completes before the store takes it: a tile covering
// the task's pixels for the job's frame parameters, a learning part covering its paths, a grid learned
// for the job's parameters.
#pragma once
#include <string>

#include "server/asset_store.h"
#include "server/job_store.h"

namespace envgrid {

// Empty when the uploaded result `digest` fits the task; else why not, naming the result.
std::string validate_result(const AssetStore& assets, uint64_t max_asset_bytes, TaskKind kind,
                            const nlohmann::json& request, const PixelRect& rect, const PathRange& paths,
                            const std::string& digest);

}  // namespace envgrid
