// The prepass counted in the image (issue 22, "the prepass counts"): every learning path is a camera
// path through a pixel whose radiance is an unbiased estimate of that pixel, brute force to the render's
// max depth (learning_path.h). After the render, each pixel's value becomes the weighted mean
//   (n_r R + rho sum_k x_k) / (n_r + rho n_p)
// of its n_r render samples (mean R) and its n_p prepass samples x_k, rho the ratio of a render
// sample's variance to a prepass sample's: the inverse-variance weighting of two unbiased estimators
// (Mueller et al. 2017 weight their training iterations so). rho is one number for the frame, estimated
// from the whole image (the render's variance channel; the prepass samples' spread about the render's
// mean, less the render's own variance), so a pixel's weight does not follow its own samples' luck; its
// dependence on the image is a bias of order 1 / pixels. Deterministic: paths are read in index order,
// pixels in row order, so any thread count, tiling or farm split gives the same bits.
#pragma once
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "common/image/image.h"

namespace envgrid {

struct PrepassCount {
  uint64_t paths = 0;           // prepass samples counted
  uint64_t pixels = 0;          // pixels that got at least one
  double weight = 0;            // rho
  double render_variance = 0;   // mean relative variance of a render sample, over those pixels
  double prepass_variance = 0;  // ... of a prepass sample
  std::string summary() const;  // for the log and the EXR
};

// rho is clamped to [0, kMaxPrepassWeight]: a prepass sample never counts for more than two render samples
// (the estimate is noisy where the prepass is small; a prepass sample draws its light by a fixed mixture,
// rarely better than the render's sampler).
constexpr double kMaxPrepassWeight = 2.0;

// Counts the prepass paths [0, path_radiance.size() / 3) of an image width x height in it, in place:
// values, variances (var n_r / (n_r + rho n_p): a prepass sample taken as 1/rho render samples), the
// sample counts (n_r + n_p) and the error channel. The image must carry its noise channels (a rendered
// frame does). Pixels the render did not reach (an interrupted frame) are left alone. Throws
// std::invalid_argument naming the mismatch when the sizes do not agree.
PrepassCount count_prepass(Image& image, const std::vector<float>& path_radiance);

// The EXR's record of it: "prepassSamples" = the summary.
inline std::pair<std::string, std::string> prepass_count_entry(const PrepassCount& c) {
  return {"prepassSamples", c.summary()};
}

}  // namespace envgrid
