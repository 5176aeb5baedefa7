// A float RGBA image, row-major from the top row; the unit of output for buckets and frames.
#pragma once
#include <string>
#include <utility>
#include <vector>

namespace envgrid {

struct PixelRect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // half-open
  int width() const { return x1 - x0; }
  int height() const { return y1 - y0; }
  size_t pixel_count() const { return size_t(width()) * size_t(height()); }
};

struct Image {
  int width = 0, height = 0;
  std::vector<float> rgba;  // width * height * 4
  Image() = default;
  Image(int w, int h) : width(w), height(h), rgba(size_t(w) * h * 4, 0.0f) {}
  float* pixel(int x, int y) { return &rgba[(size_t(y) * width + x) * 4]; }
  const float* pixel(int x, int y) const { return &rgba[(size_t(y) * width + x) * 4]; }
  // Copies a bucket's pixels (bucket.width() x bucket.height() x 4) into place.
  void paste(const PixelRect& bucket, const std::vector<float>& pixels);
};

using ImageMetadata = std::vector<std::pair<std::string, std::string>>;

// OpenEXR RGBA, float or half, with string attributes (prefixed "envgrid:"). Throws on failure.
void write_exr(const std::string& path, const Image& image, const ImageMetadata& metadata, bool half = false);
// Reads any RGBA/RGB image as float (tests, benchmarks, references). Metadata attributes are returned.
Image read_image(const std::string& path, ImageMetadata* metadata = nullptr);
// sRGB 8-bit preview with exposure in stops (value * 2^exposure, then clamp and encode); zlib level
// 0-9 (a live preview, sent once and replaced, takes 1: its encoding was half its cost at 6).
void write_preview_png(const std::string& path, const Image& image, float exposure_stops = 0.0f,
                       int compression_level = 6);
// The image made `width` pixels wide (the height in proportion, at least 1), each pixel the area-weighted
// mean of the pixels it covers (a box filter; the image's mean is kept). A width at or above the image's
// returns a copy.
Image shrunk_to_width(const Image& image, int width);

}  // namespace envgrid
