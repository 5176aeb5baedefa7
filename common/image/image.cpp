#include "common/image/image.h"

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace envgrid {

void Image::paste(const PixelRect& b, const std::vector<float>& pixels) {
  for (int y = b.y0; y < b.y1; ++y)
    std::memcpy(pixel(b.x0, y), &pixels[size_t(y - b.y0) * b.width() * 4], size_t(b.width()) * 4 * sizeof(float));
}

void write_exr(const std::string& path, const Image& image, const ImageMetadata& metadata, bool half) {
  auto out = OIIO::ImageOutput::create(path);
  if (!out) throw std::runtime_error(path + ": cannot create an EXR writer (" + OIIO::geterror() + ")");
  OIIO::ImageSpec spec(image.width, image.height, 4, half ? OIIO::TypeDesc::HALF : OIIO::TypeDesc::FLOAT);
  spec.channelnames = {"R", "G", "B", "A"};
  spec.alpha_channel = 3;
  spec.attribute("compression", "zip");
  for (const auto& [k, v] : metadata) spec.attribute("envgrid:" + k, v);
  if (!out->open(path, spec)) throw std::runtime_error(path + ": cannot open for writing (" + out->geterror() + ")");
  if (!out->write_image(OIIO::TypeDesc::FLOAT, image.rgba.data()))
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
