// Image helpers of the live preview: the box-filtered thumbnail and the PNG's compression level.
#include <gtest/gtest.h>

#include <cmath>

#include "common/image/image.h"
#include "tests/unit/fixtures.h"

namespace envgrid {
namespace {

Image pattern(int w, int h) {
  Image img(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float* p = img.pixel(x, y);
      p[0] = float((x * 7 + y * 13) % 17) / 16.0f;
      p[1] = float(x) / float(w);
      p[2] = (x + y) % 2 ? 4.0f : 0.25f;  // a checkerboard with a high dynamic range
      p[3] = 1.0f;
    }
  return img;
}

double mean(const Image& img, int c) {
  double s = 0;
  for (size_t i = 0; i < size_t(img.width) * img.height; ++i) s += img.rgba[i * 4 + c];
  return s / (double(img.width) * img.height);
}

TEST(Image, ShrunkToWidthIsAnAreaMeanThatKeepsTheImageMean) {
  const Image src = pattern(37, 23);
  for (int width : {36, 20, 10, 3, 1}) {
    const Image out = shrunk_to_width(src, width);
    EXPECT_EQ(out.width, width);
    EXPECT_EQ(out.height, std::max(1, int(std::lround(23.0 * width / 37))));
    for (int c = 0; c < 4; ++c) EXPECT_NEAR(mean(out, c), mean(src, c), 1e-5) << width << " channel " << c;
  }
  // Halving an even image averages each 2 x 2 block exactly; a checkerboard becomes flat.
  const Image even = pattern(16, 8), half = shrunk_to_width(even, 8);
  ASSERT_EQ(half.height, 4);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 8; ++x)
      for (int c = 0; c < 4; ++c) {
        const float expected = (even.pixel(2 * x, 2 * y)[c] + even.pixel(2 * x + 1, 2 * y)[c] +
                                even.pixel(2 * x, 2 * y + 1)[c] + even.pixel(2 * x + 1, 2 * y + 1)[c]) /
                               4;
        EXPECT_NEAR(half.pixel(x, y)[c], expected, 1e-6f);
      }
  EXPECT_FLOAT_EQ(half.pixel(3, 2)[2], (4.0f + 0.25f) / 2);
  // At or above the image's width: the image itself.
  EXPECT_EQ(shrunk_to_width(src, 37).rgba, src.rgba);
  EXPECT_EQ(shrunk_to_width(src, 1000).rgba, src.rgba);
}

TEST(Image, PreviewCompressionLevelsDecodeToTheSamePixels) {
  const Image src = pattern(64, 40);
  const auto dir = test::temp_dir("preview_levels");
  write_preview_png((dir / "fast.png").string(), src, 0.0f, 1);
  write_preview_png((dir / "compact.png").string(), src, 0.0f, 9);
  const Image fast = read_image((dir / "fast.png").string()), compact = read_image((dir / "compact.png").string());
  EXPECT_EQ(fast.width, 64);
  EXPECT_EQ(fast.rgba, compact.rgba);
  EXPECT_GT(mean(fast, 1), 0.1);  // not an empty image
}

}  // namespace
}  // namespace envgrid
