// Error of a rendered image against a reference, per pixel and per block (docs/method/algorithm.md §7's relMSE):
// what the speed-against-error bench reports and what the sampler's "never lose a region" tests assert.
// A reference rendered in two independent halves A and B has its own noise subtracted: E[(I - R)^2] =
// MSE(I) + Var(R), and ((A - B) / 2)^2 estimates Var(R) without bias (so a pixel's term can be negative).
#pragma once
#include <vector>

#include "common/image/image.h"

namespace envgrid {

struct ErrorReference {
  const Image* mean = nullptr;
  const Image* half_a = nullptr;  // both or neither
  const Image* half_b = nullptr;
};

// Per pixel: the mean over RGB of ((exposure (I - R))^2 - noise) / ((exposure D)^2 + 1e-2), D the
// reference itself or `denominator` (a part of an image scored in the whole image's units).
std::vector<double> pixel_rel_mse(const Image& image, const ErrorReference& reference, double exposure = 1.0,
                                  const Image* denominator = nullptr);

// Blocks of block x block pixels (the last row and column of blocks may be smaller): each block's mean
// pixel term, in row-major block order.
struct BlockErrors {
  int blocks_x = 0, blocks_y = 0;
  std::vector<double> error;
};
BlockErrors block_rel_mse(const std::vector<double>& pixel_error, int width, int height, int block);

// The blocks sorted from the worst down: how much of the summed block error the worst `fraction` of
// them hold (at least one block), and their mean error.
struct ErrorTail {
  int blocks = 0;    // blocks in the tail
  double share = 0;  // of the summed error (0 when the sum is not positive)
  double mean = 0;   // mean error of the tail's blocks
};
ErrorTail worst_blocks(const std::vector<double>& block_error, double fraction);

}  // namespace envgrid
