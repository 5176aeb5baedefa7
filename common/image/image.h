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

// What a rendered image carries beside its colour, per pixel, row-major: the samples its value took,
// the variance of that value per RGB channel (its samples' variance over their count), and from them
// (error_channel) its estimated relative error, the pixel's expected term of the image's relMSE.
struct NoiseChannels {
  std::vector<float> samples;   // one per pixel
  std::vector<float> variance;  // three per pixel
  std::vector<float> error;     // one per pixel, once error_channel has run
  bool empty() const { return samples.empty(); }
};

struct Image {
  int width = 0, height = 0;
  std::vector<float> rgba;  // width * height * 4
  NoiseChannels noise;      // width * height each, or empty (an image read without them, a preview)
  Image() = default;
  Image(int w, int h) : width(w), height(h), rgba(size_t(w) * h * 4, 0.0f) {}
  float* pixel(int x, int y) { return &rgba[(size_t(y) * width + x) * 4]; }
  const float* pixel(int x, int y) const { return &rgba[(size_t(y) * width + x) * 4]; }
  // Zeroed sample counts and variances, for buckets to be pasted into.
  void add_noise_channels();
  // Copies a bucket's pixels (bucket.width() x bucket.height() x 4) into place, and its sample
  // counts and variances when given (after add_noise_channels). Buckets that do not overlap may be
  // pasted from several threads at once.
  void paste(const PixelRect& bucket, const std::vector<float>& pixels, const NoiseChannels* bucket_noise = nullptr);
};

// Fills the error channel from the variances: per pixel the mean over RGB of variance / (D^2 + floor),
// D the mean of the up-to-8 neighbours' values (not the pixel's own: a rare bright sample would raise
// the denominator of the variance it makes), floor (0.1 / 0.18 L)^2 with L the image's mean luminance:
// the bench's relMSE once the image is exposed to a mean of 0.18. No-op without variances.
void error_channel(Image& image);
// The mean of pixel (x, y)'s up-to-8 neighbours, per RGB channel (the pixel itself in a 1x1 image):
// the value a pixel's error is relative to, unmoved by its own samples' luck.
void neighbour_mean(const Image& image, int x, int y, double mean[3]);
// ... with a given floor (a part of an image scored in the whole image's units: a farm tile).
void error_channel(Image& image, double floor);
double mean_luminance(const Image& image);
// That floor for an image of mean luminance L: (0.1 / 0.18 L)^2, the bench's relMSE of an image exposed
// to a mean of 0.18, where the floor is 0.1^2. The noise threshold weighs its pilots by the same.
double relative_variance_floor(double mean_luminance);
// The image's estimated relMSE: the mean of its error channel (0 without one) ...
double estimated_rel_mse(const Image& image);
// ... and as the EXR's "estimatedRelMSE" attribute, 4 significant digits.
std::pair<std::string, std::string> estimated_rel_mse_entry(const Image& image);

using ImageMetadata = std::vector<std::pair<std::string, std::string>>;

// OpenEXR RGBA, float or half, with string attributes (prefixed "envgrid:"), and the noise channels
// as float "noise.samples" and "noise.error" when the image has them. Throws on failure.
void write_exr(const std::string& path, const Image& image, const ImageMetadata& metadata, bool half = false);
// Reads any RGBA/RGB image as float (tests, benchmarks, references), with its noise channels when it
// has both. Metadata attributes are returned.
Image read_image(const std::string& path, ImageMetadata* metadata = nullptr);
// sRGB 8-bit preview with exposure in stops (value * 2^exposure, then clamp and encode); zlib level
// 0-9 (a live preview, sent once and replaced, takes 1: its encoding was half its cost at 6).
void write_preview_png(const std::string& path, const Image& image, float exposure_stops = 0.0f,
                       int compression_level = 6);
// The noise.samples channel as an 8-bit grey PNG, linear in the count: white is the image's most, black
// none. Throws naming the file when the image has no such channel.
void write_samples_png(const std::string& path, const Image& image);
// The image made `width` pixels wide (the height in proportion, at least 1), each pixel the area-weighted
// mean of the pixels it covers (a box filter; the image's mean is kept). A width at or above the image's
// returns a copy.
Image shrunk_to_width(const Image& image, int width);

}  // namespace envgrid
