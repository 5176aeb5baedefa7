#include "common/image/image.h"

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "common/math/vec.h"

namespace envgrid {

void Image::paste(const PixelRect& b, const std::vector<float>& pixels, const NoiseChannels* bucket_noise) {
  for (int y = b.y0; y < b.y1; ++y)
    std::memcpy(pixel(b.x0, y), &pixels[size_t(y - b.y0) * b.width() * 4], size_t(b.width()) * 4 * sizeof(float));
  if (!bucket_noise || bucket_noise->empty()) return;
  // Never allocated here: buckets are pasted from many threads at once.
  if (noise.samples.size() != size_t(width) * height || noise.variance.size() != size_t(width) * height * 3)
    throw std::logic_error("Image::paste: noise channels given, but the image has none (add_noise_channels)");
  for (int y = b.y0; y < b.y1; ++y) {
    const size_t from = size_t(y - b.y0) * b.width(), to = size_t(y) * width + b.x0;
    std::memcpy(&noise.samples[to], &bucket_noise->samples[from], size_t(b.width()) * sizeof(float));
    std::memcpy(&noise.variance[to * 3], &bucket_noise->variance[from * 3], size_t(b.width()) * 3 * sizeof(float));
  }
}

double relative_variance_floor(double mean_luminance) {
  const double f = 0.1 / 0.18 * mean_luminance;
  return std::max(f * f, 1e-12);  // a black frame: any variance is then noise worth samples
}

double mean_luminance(const Image& image) {
  const size_t pixels = size_t(image.width) * image.height;
  double sum = 0;
  for (size_t i = 0; i < pixels; ++i) {
    const float* p = &image.rgba[i * 4];
    sum += luminance({p[0], p[1], p[2]});
  }
  return sum / double(std::max<size_t>(1, pixels));
}

void error_channel(Image& image) { error_channel(image, relative_variance_floor(mean_luminance(image))); }

void neighbour_mean(const Image& image, int x, int y, double mean[3]) {
  mean[0] = mean[1] = mean[2] = 0;
  int count = 0;
  for (int ny = std::max(0, y - 1); ny <= std::min(image.height - 1, y + 1); ++ny)
    for (int nx = std::max(0, x - 1); nx <= std::min(image.width - 1, x + 1); ++nx) {
      if (nx == x && ny == y && image.width * image.height > 1) continue;
      for (int c = 0; c < 3; ++c) mean[c] += image.pixel(nx, ny)[c];
      ++count;
    }
  for (int c = 0; c < 3; ++c) mean[c] /= count;
}

void error_channel(Image& image, double floor) {
  if (image.noise.variance.empty()) return;
  const size_t pixels = size_t(image.width) * image.height;
  image.noise.error.assign(pixels, 0.0f);
  for (int y = 0; y < image.height; ++y)
    for (int x = 0; x < image.width; ++x) {
      double around[3];
      neighbour_mean(image, x, y, around);
      const size_t i = size_t(y) * image.width + x;
      double e = 0;
      for (int c = 0; c < 3; ++c) {
        const double d = around[c];
        e += image.noise.variance[i * 3 + size_t(c)] / (d * d + floor);
      }
      image.noise.error[i] = float(e / 3);
    }
}

void Image::add_noise_channels() {
  noise.samples.assign(size_t(width) * height, 0.0f);
  noise.variance.assign(size_t(width) * height * 3, 0.0f);
  noise.error.clear();
}

double estimated_rel_mse(const Image& image) {
  if (image.noise.error.empty()) return 0;
  double sum = 0;
  for (float e : image.noise.error) sum += e;
  return sum / double(image.noise.error.size());
}

std::pair<std::string, std::string> estimated_rel_mse_entry(const Image& image) {
  char text[32];
  std::snprintf(text, sizeof text, "%.4g", estimated_rel_mse(image));
  return {"estimatedRelMSE", text};
}

namespace {
const char* const kNoiseChannelNames[2] = {"noise.samples", "noise.error"};
}  // namespace

void write_exr(const std::string& path, const Image& image, const ImageMetadata& metadata, bool half) {
  auto out = OIIO::ImageOutput::create(path);
  if (!out) throw std::runtime_error(path + ": cannot create an EXR writer (" + OIIO::geterror() + ")");
  const bool with_noise = !image.noise.error.empty();
  const OIIO::TypeDesc colour = half ? OIIO::TypeDesc::HALF : OIIO::TypeDesc::FLOAT;
  OIIO::ImageSpec spec(image.width, image.height, with_noise ? 6 : 4, colour);
  spec.channelnames = {"R", "G", "B", "A"};
  if (with_noise) {  // float even in a half image: sample counts above 2048 would round
    spec.channelnames.insert(spec.channelnames.end(), std::begin(kNoiseChannelNames), std::end(kNoiseChannelNames));
    spec.channelformats = {colour, colour, colour, colour, OIIO::TypeDesc::FLOAT, OIIO::TypeDesc::FLOAT};
  }
  spec.alpha_channel = 3;
  spec.attribute("compression", "zip");
  for (const auto& [k, v] : metadata) spec.attribute("envgrid:" + k, v);
  if (!out->open(path, spec)) throw std::runtime_error(path + ": cannot open for writing (" + out->geterror() + ")");
  std::vector<float> interleaved;
  const float* data = image.rgba.data();
  if (with_noise) {
    const size_t pixels = size_t(image.width) * image.height;
    interleaved.resize(pixels * 6);
    for (size_t i = 0; i < pixels; ++i) {
      std::memcpy(&interleaved[i * 6], &image.rgba[i * 4], 4 * sizeof(float));
      interleaved[i * 6 + 4] = image.noise.samples[i];
      interleaved[i * 6 + 5] = image.noise.error[i];
    }
    data = interleaved.data();
  }
  if (!out->write_image(OIIO::TypeDesc::FLOAT, data))
    throw std::runtime_error(path + ": write failed (" + out->geterror() + ")");
  if (!out->close()) throw std::runtime_error(path + ": close failed (" + out->geterror() + ")");
}

Image read_image(const std::string& path, ImageMetadata* metadata) {
  auto in = OIIO::ImageInput::open(path);
  if (!in) throw std::runtime_error(path + ": cannot read image (" + OIIO::geterror() + ")");
  const auto& spec = in->spec();
  Image img(spec.width, spec.height);
  std::vector<float> buf(size_t(spec.width) * spec.height * spec.nchannels);
  if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, buf.data()))
    throw std::runtime_error(path + ": decode failed (" + in->geterror() + ")");
  for (size_t i = 0; i < size_t(spec.width) * spec.height; ++i)
    for (int c = 0; c < 4; ++c)
      img.rgba[i * 4 + c] =
          c < spec.nchannels ? buf[i * spec.nchannels + c] : (c == 3 ? 1.0f : buf[i * spec.nchannels]);
  int noise_channel[2] = {-1, -1};
  for (int c = 0; c < spec.nchannels; ++c)
    for (int k = 0; k < 2; ++k)
      if (spec.channelnames[size_t(c)] == kNoiseChannelNames[k]) noise_channel[k] = c;
  if (noise_channel[0] >= 0 && noise_channel[1] >= 0) {  // the variances are not written
    const size_t pixels = size_t(spec.width) * spec.height;
    img.noise.samples.resize(pixels);
    img.noise.error.resize(pixels);
    for (size_t i = 0; i < pixels; ++i) {
      img.noise.samples[i] = buf[i * spec.nchannels + noise_channel[0]];
      img.noise.error[i] = buf[i * spec.nchannels + noise_channel[1]];
    }
  }
  if (metadata)
    for (const auto& p : spec.extra_attribs) metadata->push_back({p.name().string(), p.get_string()});
  return img;
}

void write_preview_png(const std::string& path, const Image& image, float exposure_stops, int compression_level) {
  const float scale = std::exp2(exposure_stops);
  std::vector<unsigned char> px(size_t(image.width) * image.height * 3);
  for (size_t i = 0; i < size_t(image.width) * image.height; ++i)
    for (int c = 0; c < 3; ++c) {
      float v = image.rgba[i * 4 + c] * scale;
      v = std::isfinite(v) ? std::clamp(v, 0.0f, 1.0f) : 0.0f;
      float e = v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1 / 2.4f) - 0.055f;
      px[i * 3 + c] = (unsigned char)std::lround(e * 255.0f);
    }
  auto out = OIIO::ImageOutput::create(path);
  if (!out) throw std::runtime_error(path + ": cannot create a PNG writer (" + OIIO::geterror() + ")");
  OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::UINT8);
  spec.attribute("png:compressionLevel", std::clamp(compression_level, 0, 9));
  if (!out->open(path, spec) || !out->write_image(OIIO::TypeDesc::UINT8, px.data()) || !out->close())
    throw std::runtime_error(path + ": PNG write failed (" + out->geterror() + ")");
}

void write_samples_png(const std::string& path, const Image& image) {
  if (image.noise.samples.empty())
    throw std::runtime_error(path + ": the image has no noise.samples channel to show (an EXR from before them?)");
  const float most = std::max(1.0f, *std::max_element(image.noise.samples.begin(), image.noise.samples.end()));
  std::vector<unsigned char> px(image.noise.samples.size());
  for (size_t i = 0; i < px.size(); ++i)
    px[i] = (unsigned char)std::lround(std::clamp(image.noise.samples[i] / most, 0.0f, 1.0f) * 255.0f);
  auto out = OIIO::ImageOutput::create(path);
  if (!out) throw std::runtime_error(path + ": cannot create a PNG writer (" + OIIO::geterror() + ")");
  OIIO::ImageSpec spec(image.width, image.height, 1, OIIO::TypeDesc::UINT8);
  if (!out->open(path, spec) || !out->write_image(OIIO::TypeDesc::UINT8, px.data()) || !out->close())
    throw std::runtime_error(path + ": PNG write failed (" + out->geterror() + ")");
}

namespace {
// The source pixels [i0, i1] that output pixel `o` covers at `scale` source pixels per output pixel,
// with the first and last one's covered fractions.
struct Span {
  int first = 0, last = 0;
  float first_weight = 1, last_weight = 1;
};
Span span_of(int o, double scale, int size) {
  const double a = o * scale, b = std::min(double(size), (o + 1) * scale);
  Span s;
  s.first = int(a);
  s.last = std::min(size - 1, std::max(s.first, int(std::ceil(b)) - 1));
  s.first_weight = float(std::min(b, double(s.first + 1)) - a);
  s.last_weight = s.last == s.first ? s.first_weight : float(b - s.last);
  return s;
}
}  // namespace

Image shrunk_to_width(const Image& image, int width) {
  if (width >= image.width || image.width == 0 || image.height == 0) return image;
  width = std::max(width, 1);
  const int height = std::max(1, int(std::lround(double(image.height) * width / image.width)));
  const double sx = double(image.width) / width, sy = double(image.height) / height;
  Image out(width, height);
  std::vector<Span> columns(width);
  for (int x = 0; x < width; ++x) columns[x] = span_of(x, sx, image.width);
  for (int y = 0; y < height; ++y) {
    const Span rows = span_of(y, sy, image.height);
    for (int x = 0; x < width; ++x) {
      const Span& cols = columns[x];
      double sum[4] = {0, 0, 0, 0}, area = 0;
      for (int j = rows.first; j <= rows.last; ++j) {
        const double wy = j == rows.first ? rows.first_weight : (j == rows.last ? rows.last_weight : 1.0);
        for (int i = cols.first; i <= cols.last; ++i) {
          const double w = wy * (i == cols.first ? cols.first_weight : (i == cols.last ? cols.last_weight : 1.0));
          const float* p = image.pixel(i, j);
          for (int c = 0; c < 4; ++c) sum[c] += w * p[c];
          area += w;
        }
      }
      float* q = out.pixel(x, y);
      for (int c = 0; c < 4; ++c) q[c] = area > 0 ? float(sum[c] / area) : 0.0f;
    }
  }
  return out;
}

}  // namespace envgrid
