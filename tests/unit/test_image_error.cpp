// The error measures of the speed-against-error bench and of the sampler's region tests: relMSE per
// pixel with the reference's noise subtracted, block means, and the worst blocks' share.
#include <gtest/gtest.h>

#include <cmath>

#include "common/image/image_error.h"
#include "common/sampling/rng.h"

namespace envgrid {
namespace {

Image flat(int w, int h, float v) {
  Image img(w, h);
  for (size_t i = 0; i < img.rgba.size(); ++i) img.rgba[i] = v;
  return img;
}

TEST(ImageError, PixelRelMseIsAlgorithmSevenAndSubtractsTheReferenceNoise) {
  const Image ref = flat(3, 2, 0.5f);
  Image img = ref;
  img.pixel(1, 1)[0] = 0.8f;  // one channel off by 0.3
  ErrorReference r{&ref};
  const std::vector<double> e = pixel_rel_mse(img, r);
  ASSERT_EQ(e.size(), 6u);
  EXPECT_NEAR(e[4], 0.09 / (0.25 + 1e-2) / 3, 1e-6);
  EXPECT_EQ(e[0], 0.0);
  // With halves 0.4 and 0.6 (mean 0.5), ((A - B) / 2)^2 = 0.01 per channel leaves the noise's share out.
  const Image a = flat(3, 2, 0.4f), b = flat(3, 2, 0.6f);
  const std::vector<double> en = pixel_rel_mse(img, ErrorReference{&ref, &a, &b});
  EXPECT_NEAR(en[0], -0.01 / 0.26, 1e-6);
  EXPECT_NEAR(en[4], (0.09 - 0.01) / 0.26 / 3 - 2 * 0.01 / 0.26 / 3, 1e-6);
  const Image small = flat(2, 2, 0.5f);
  EXPECT_THROW(pixel_rel_mse(small, r), std::invalid_argument);
}

TEST(ImageError, NoiseSubtractionMakesTheExpectedErrorTheImagesOwn) {
  // An image with known variance against a noisy two-half reference: the mean term estimates the
  // image's own relMSE, not its sum with the reference's noise.
  const int W = 200, H = 200;
  const double sigma_img = 0.05, sigma_half = 0.08;
  Image img(W, H), a(W, H), b(W, H), mean(W, H);
  PixelRng rng(3, 0, 0, 0);
  auto gauss = [&] {
    const double u1 = std::max(1e-12, double(rng.next_float())), u2 = rng.next_float();
    return std::sqrt(-2 * std::log(u1)) * std::cos(2 * M_PI * u2);
  };
  for (size_t i = 0; i < img.rgba.size(); ++i) {
    img.rgba[i] = float(1 + sigma_img * gauss());
    a.rgba[i] = float(1 + sigma_half * gauss());
    b.rgba[i] = float(1 + sigma_half * gauss());
    mean.rgba[i] = 0.5f * (a.rgba[i] + b.rgba[i]);
  }
  const std::vector<double> e = pixel_rel_mse(img, ErrorReference{&mean, &a, &b});
  double s = 0;
  for (double x : e) s += x;
  s /= double(e.size());
  const double expected = sigma_img * sigma_img / (1 + 1e-2);
  EXPECT_NEAR(s, expected, 0.1 * expected);
  // Without the subtraction the reference's variance (sigma_half^2 / 2) is counted too.
  const std::vector<double> raw = pixel_rel_mse(img, ErrorReference{&mean});
  double r = 0;
  for (double x : raw) r += x;
  EXPECT_GT(r / double(raw.size()), 1.5 * expected);
}

TEST(ImageError, BlocksAverageTheirPixelsAndTheTailNamesTheWorst) {
  // 5 x 3 pixels in blocks of 2: 3 x 2 blocks, the last column and row smaller.
  std::vector<double> px(15);
  for (int i = 0; i < 15; ++i) px[size_t(i)] = i;
  const BlockErrors b = block_rel_mse(px, 5, 3, 2);
  ASSERT_EQ(b.blocks_x, 3);
  ASSERT_EQ(b.blocks_y, 2);
  EXPECT_DOUBLE_EQ(b.error[0], (0 + 1 + 5 + 6) / 4.0);
  EXPECT_DOUBLE_EQ(b.error[2], (4 + 9) / 2.0);
  EXPECT_DOUBLE_EQ(b.error[5], 14.0);
  EXPECT_THROW(block_rel_mse(px, 4, 3, 2), std::invalid_argument);
  const std::vector<double> blocks = {1, 9, 2, 3, 5};
  const ErrorTail t = worst_blocks(blocks, 0.01);  // at least one block
  EXPECT_EQ(t.blocks, 1);
  EXPECT_DOUBLE_EQ(t.mean, 9.0);
  EXPECT_DOUBLE_EQ(t.share, 9.0 / 20.0);
  const ErrorTail t2 = worst_blocks(blocks, 0.4);
  EXPECT_EQ(t2.blocks, 2);
  EXPECT_DOUBLE_EQ(t2.mean, 7.0);
  EXPECT_EQ(worst_blocks({}, 0.05).blocks, 0);
}

}  // namespace
}  // namespace envgrid
