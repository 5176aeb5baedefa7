#include "common/render/renderer.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "common/lightgrid/light_grid.h"
#include "common/util/interrupt.h"
#include "common/util/log.h"
#include "common/util/parallel.h"

namespace envgrid {

const char* sampler_name(SamplerKind k) { return k == SamplerKind::classic ? "classic" : "adaptive"; }

void camera_ray(const Camera& c, int width, int height, float px, float py, Vec3& origin, Vec3& direction) {
  const float tan_half = std::tan(0.5f * c.yfov);
  const float aspect = float(width) / float(height);
  const float sx = (2.0f * px / float(width) - 1.0f) * tan_half * aspect;
  const float sy = (1.0f - 2.0f * py / float(height)) * tan_half;
  origin = c.position;
  direction = normalize(c.forward + c.right * sx + c.up * sy);
}

namespace {
// Sample s of pixel (x, y): its counter-based random numbers, its camera ray, its path.
template <class EnvLight>
Vec3 trace_pixel_sample(const RenderJob& job, const EnvLight& light, int x, int y, int s, RayCounters& rays,
                        PathComponents* components = nullptr) {
  PixelRng rng(job.seed, uint32_t(x), uint32_t(y), uint32_t(s));
  float jx = rng.next_float(), jy = rng.next_float();
  Vec3 o, d;
  camera_ray(job.camera, job.width, job.height, float(x) + jx, float(y) + jy, o, d);
  return trace_path(*job.scene, *job.env, light, job.path, o, d, rng, rays, components);
}

// A pixel's value (the mean of its n samples) into `out`, and its sample count and error estimate into
// `noise`, all at the pixel's place in bucket r.
void write_pixel(std::vector<float>& out, NoiseChannels& noise, const PixelRect& r, int x, int y,
                 const PixelMoments& m) {
  const size_t at = size_t(y - r.y0) * r.width() + (x - r.x0);
  const int n = m.samples();
  const float inv = 1.0f / float(n);
  float* px = &out[at * 4];
  for (int c = 0; c < 3; ++c) px[c] = float(m.sum[c]) * inv;
  px[3] = 1.0f;
  noise.samples[at] = float(n);
  for (int c = 0; c < 3; ++c) noise.variance[at * 3 + size_t(c)] = float(m.variance_of_mean(c));
}

// The relative variance per sample of the region around pixel (x, y), from its up-to-8 neighbours'
// pilots (its own left out): per channel their mean per-sample variance over (their mean value^2 +
// floor), averaged over RGB, as error_channel weighs a pixel. Pooling the neighbours keeps one pilot's
// luck from deciding a count. Infinity where the pixel has no neighbour or a pilot of one sample.
double neighbour_relative_variance(const std::vector<PixelMoments>& pilots, const PixelRect& around, double floor,
                                   int x, int y) {
  double variance[3] = {0, 0, 0}, value[3] = {0, 0, 0};
  int count = 0;
  for (int ny = std::max(around.y0, y - 1); ny <= std::min(around.y1 - 1, y + 1); ++ny)
    for (int nx = std::max(around.x0, x - 1); nx <= std::min(around.x1 - 1, x + 1); ++nx) {
      if (nx == x && ny == y) continue;
      const PixelMoments& m = pilots[size_t(ny - around.y0) * around.width() + (nx - around.x0)];
      const int n = m.samples();
      for (int c = 0; c < 3; ++c) {
        variance[c] += m.variance_of_mean(c) * n;
        value[c] += m.mean(c);
      }
      ++count;
    }
  if (count == 0) return std::numeric_limits<double>::infinity();
  double v = 0;
  for (int c = 0; c < 3; ++c) {
    const double mean = value[c] / count;
    v += variance[c] / count / (mean * mean + floor);
  }
  return v / 3;  // infinity or NaN from a one-sample pilot: samples_for_threshold then gives the most
}

// Per-pixel adaptive sampling. Every pixel of the bucket and of the ring of pixels around it traces
// its pilot, samples 0 .. pilot-1; a pixel's sample count is then sized from its neighbours' pilots,
// never its own, and its value is the mean of samples 0 .. count-1, pilot included. Its samples are
// independent of its count, so its value is unbiased. (Stopping once a pixel's own samples look
// converged darkened a sunlit interior by 1-4 %: the pixels that stop early are those whose rare
// bright paths have not come yet; a separate pilot per pixel was unbiased but cost its samples.) The
// ring's pilots are traced again by the neighbouring bucket: the same numbers, so any tiling agrees.
template <class EnvLight>
void render_bucket_adaptive(const RenderJob& job, const EnvLight& light, const PixelRect& r, std::vector<float>& out,
                            NoiseChannels& noise, BucketStats& stats) {
  const int pilot = first_check_spp(job);
  const double floor = relative_variance_floor(job.frame_luminance);
  const PixelRect around{std::max(0, r.x0 - 1), std::max(0, r.y0 - 1), std::min(job.width, r.x1 + 1),
                         std::min(job.height, r.y1 + 1)};
  std::vector<PixelMoments> pilots(around.pixel_count());
  for (int y = around.y0; y < around.y1; ++y)
    for (int x = around.x0; x < around.x1; ++x) {
      PixelMoments& m = pilots[size_t(y - around.y0) * around.width() + (x - around.x0)];
      for (int s = 0; s < pilot; ++s) m.add(trace_pixel_sample(job, light, x, y, s, stats.rays));
    }
  stats.samples += uint64_t(around.pixel_count()) * uint64_t(pilot);
  for (int y = r.y0; y < r.y1; ++y) {
    if (interrupt_requested()) throw Interrupted();  // as render_bucket_with
    for (int x = r.x0; x < r.x1; ++x) {
      const double v = neighbour_relative_variance(pilots, around, floor, x, y);
      const int n = samples_for_threshold(v, job.noise_threshold, pilot, job.spp);
      PixelMoments m = pilots[size_t(y - around.y0) * around.width() + (x - around.x0)];
      for (int s = pilot; s < n; ++s) m.add(trace_pixel_sample(job, light, x, y, s, stats.rays));
      write_pixel(out, noise, r, x, y, m);
      stats.samples += uint64_t(n - pilot);
    }
  }
}

template <class EnvLight>
void render_bucket_with(const RenderJob& job, const EnvLight& light, const PixelRect& r, std::vector<float>& out,
                        NoiseChannels& noise, BucketStats& stats) {
  if (job.noise_threshold > 0) return render_bucket_adaptive(job, light, r, out, noise, stats);
  for (int y = r.y0; y < r.y1; ++y) {
    // A bucket of many samples is seconds of work: an interrupt abandons it row by row (render_frame
    // leaves it out of the partial image), so that Ctrl-C ends a render in under a second on any load.
    if (interrupt_requested()) throw Interrupted();
    for (int x = r.x0; x < r.x1; ++x) {
      PixelMoments m;
      for (int s = 0; s < job.spp; ++s) m.add(trace_pixel_sample(job, light, x, y, s, stats.rays));
      write_pixel(out, noise, r, x, y, m);
      stats.samples += uint64_t(job.spp);
    }
  }
}
template <class EnvLight>
void render_components_row(const RenderJob& job, const EnvLight& light, int y,
                           std::array<Image, PathComponents::kCount>& out, RayCounters& rays) {
  for (int x = 0; x < job.width; ++x) {
    PathComponents sum;
    for (int s = 0; s < job.spp; ++s) {
      PathComponents one;
      trace_pixel_sample(job, light, x, y, s, rays, &one);
      for (int k = 0; k < PathComponents::kCount; ++k) sum.by[k] += one.by[k];
    }
    for (int k = 0; k < PathComponents::kCount; ++k) {
      float* px = out[size_t(k)].pixel(x, y);
      px[0] = sum.by[k].x / float(job.spp);
      px[1] = sum.by[k].y / float(job.spp);
      px[2] = sum.by[k].z / float(job.spp);
      px[3] = 1.0f;
    }
  }
}
}  // namespace

int first_check_spp(const RenderJob& job) {
  const int automatic = std::max(kAdaptiveCheckEvery, job.spp / 8);
  return std::min(job.spp, job.min_spp > 0 ? job.min_spp : automatic);
}

namespace {
// Traces kProbeSamples samples (indices from spp on, which no pixel value uses) at up to kProbePixels
// pixels on a regular grid with `light`; returns the number traced, their luminances summed in row
// order (the same sum for any thread count) into `luminance_sum`.
template <class EnvLight>
size_t trace_probe(const RenderJob& job, const EnvLight& light, int threads, double& luminance_sum) {
  constexpr int kProbePixels = 4096, kProbeSamples = 2;
  const int stride = std::max(1, int(std::ceil(std::sqrt(double(job.width) * job.height / kProbePixels))));
  const int columns = (job.width + stride - 1) / stride, rows = (job.height + stride - 1) / stride;
  std::vector<double> row_sum(size_t(rows), 0.0);
  parallel_for(size_t(rows), resolve_threads(threads), [&](size_t row, int) {
    RayCounters rays;
    const int y = std::min(job.height - 1, int(row) * stride + stride / 2);
    for (int column = 0; column < columns; ++column) {
      const int x = std::min(job.width - 1, column * stride + stride / 2);
      for (int s = 0; s < kProbeSamples; ++s)
        row_sum[row] += luminance(trace_pixel_sample(job, light, x, y, job.spp + s, rays));
    }
  });
  luminance_sum = 0;
  for (double r : row_sum) luminance_sum += r;
  return size_t(rows) * size_t(columns) * kProbeSamples;
}
}  // namespace

float frame_mean_luminance(const RenderJob& job, int threads) {
  if (!job.scene || !job.env || !job.classic)
    throw std::invalid_argument("frame_mean_luminance: job is missing scene or environment");
  RenderJob brute = job;
  brute.path.cache = nullptr;
  double sum = 0;
  const size_t traced = trace_probe(brute, *job.classic, threads, sum);
  return float(sum / double(traced));
}

double measure_samples_per_second(const RenderJob& job, int threads) {
  if (!job.scene || !job.env || !job.classic || (job.sampler == SamplerKind::adaptive && !job.adaptive))
    throw std::invalid_argument("measure_samples_per_second: job is missing scene, environment or light grid");
  const auto start = std::chrono::steady_clock::now();
  double sum = 0;
  const size_t traced = job.sampler == SamplerKind::classic ? trace_probe(job, *job.classic, threads, sum)
                                                            : trace_probe(job, *job.adaptive, threads, sum);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return double(traced) / std::max(seconds, 1e-6);
}

void PixelMoments::add(const Vec3& l) {
  const double v[3] = {l.x, l.y, l.z};
  for (int c = 0; c < 3; ++c) {
    sum[c] += v[c];
    squares[c] += v[c] * v[c];
  }
  ++count;
}

double PixelMoments::variance_of_mean(int c) const {
  if (count < 2) return std::numeric_limits<double>::infinity();
  const double m = mean(c);
  return std::max(0.0, (squares[c] - count * m * m) / (count - 1)) / count;
}

int samples_for_threshold(double relative_variance, double threshold, int least, int most) {
  const double wanted = std::sqrt(relative_variance) / (threshold * threshold);
  if (!(wanted < double(most))) return most;  // also infinity and NaN
  return std::clamp(int(std::ceil(wanted)), least, most);
}

std::array<Image, PathComponents::kCount> render_frame_components(const RenderJob& job, int threads) {
  if (!job.scene || !job.env || !job.classic || (job.sampler == SamplerKind::adaptive && !job.adaptive))
    throw std::invalid_argument("render_frame_components: job is missing scene, environment or light grid");
  std::array<Image, PathComponents::kCount> out;
  for (Image& img : out) img = Image(job.width, job.height);
  parallel_for(size_t(job.height), resolve_threads(threads), [&](size_t y, int) {
    RayCounters rays;
    if (job.sampler == SamplerKind::classic) render_components_row(job, *job.classic, int(y), out, rays);
    else render_components_row(job, *job.adaptive, int(y), out, rays);
  });
  return out;
}

std::vector<float> render_bucket(const RenderJob& job, const PixelRect& rect, BucketStats* stats,
                                 NoiseChannels* noise) {
  if (!job.scene || !job.env || !job.classic)
    throw std::invalid_argument("render_bucket: job is missing scene or environment");
  if (rect.x0 < 0 || rect.y0 < 0 || rect.x1 > job.width || rect.y1 > job.height || rect.x0 >= rect.x1 ||
      rect.y0 >= rect.y1)
    throw std::invalid_argument("render_bucket: rectangle outside the frame");
  if (job.spp <= 0) throw std::invalid_argument("render_bucket: spp must be positive");
  std::vector<float> out(rect.pixel_count() * 4);
  NoiseChannels local_noise;
  local_noise.samples.resize(rect.pixel_count());
  local_noise.variance.resize(rect.pixel_count() * 3);
  BucketStats local;
  if (job.sampler == SamplerKind::classic) {
    render_bucket_with(job, *job.classic, rect, out, local_noise, local);
  } else {
    if (!job.adaptive) throw std::invalid_argument("render_bucket: the adaptive sampler needs a learned light grid");
    render_bucket_with(job, *job.adaptive, rect, out, local_noise, local);
  }
  if (stats) stats->add(local);
  if (noise) *noise = std::move(local_noise);
  return out;
}

std::vector<float> render_rect_parallel(const RenderJob& job, const PixelRect& rect, int threads, BucketStats* stats,
                                        const std::function<void(size_t, size_t)>& progress, NoiseChannels* noise) {
  threads = resolve_threads(threads);
  auto parts = split_into_buckets(rect.width(), rect.height(), 16);
  Image local(rect.width(), rect.height());
  local.add_noise_channels();
  std::atomic<size_t> finished{0};
  std::vector<BucketStats> per_thread(static_cast<size_t>(threads));
  parallel_for(parts.size(), threads, [&](size_t i, int thread) {
    PixelRect p = parts[i];
    PixelRect abs{rect.x0 + p.x0, rect.y0 + p.y0, rect.x0 + p.x1, rect.y0 + p.y1};
    NoiseChannels part_noise;
    const std::vector<float> pixels = render_bucket(job, abs, &per_thread[size_t(thread)], &part_noise);
    local.paste(p, pixels, &part_noise);  // parts do not overlap
    size_t f = finished.fetch_add(1) + 1;
    if (progress) progress(f, parts.size());
  });
  if (stats)
    for (const auto& s : per_thread) stats->add(s);
  if (noise) *noise = std::move(local.noise);
  return std::move(local.rgba);
}

std::vector<PixelRect> split_into_buckets(int width, int height, int bucket_size) {
  if (bucket_size <= 0) throw std::invalid_argument("bucket size must be positive");
  std::vector<PixelRect> out;
  for (int y = 0; y < height; y += bucket_size)
    for (int x = 0; x < width; x += bucket_size)
      out.push_back({x, y, std::min(width, x + bucket_size), std::min(height, y + bucket_size)});
  return out;
}

Image render_frame(const RenderJob& given, int bucket_size, int threads, FrameStats* stats,
                   const ProgressFn& progress) {
  auto start = std::chrono::steady_clock::now();
  RenderJob job = given;
  if (job.noise_threshold > 0 && job.frame_luminance <= 0) job.frame_luminance = frame_mean_luminance(job, threads);
  const auto buckets = split_into_buckets(job.width, job.height, bucket_size);
  threads = resolve_threads(threads);
  Image image(job.width, job.height);
  image.add_noise_channels();
  std::vector<BucketStats> per_thread(static_cast<size_t>(threads));
  std::atomic<size_t> done{0};
  parallel_for(
      buckets.size(), threads,
      [&](size_t i, int thread) {
        if (interrupt_requested()) return;
        NoiseChannels noise;
        std::vector<float> pixels;
        try {
          pixels = render_bucket(job, buckets[i], &per_thread[size_t(thread)], &noise);
        } catch (const Interrupted&) {
          return;  // abandoned part way: not in the image
        }
        done.fetch_add(1, std::memory_order_relaxed);
        image.paste(buckets[i], pixels, &noise);  // buckets do not overlap
      },
      progress);
  BucketStats total;
  for (const auto& s : per_thread) total.add(s);
  if (stats) {
    stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    stats->buckets_done = done.load();
    stats->buckets_total = buckets.size();
    stats->samples = total.samples;
    stats->rays = total.rays.total();
    stats->invalid_samples = total.rays.invalid_samples;
    stats->cache_queries = total.rays.cache_queries;
    stats->cache_hits = total.rays.cache_hits;
  }
  error_channel(image);
  if (total.rays.invalid_samples > 0)
    log_warn("dropped non-finite path samples", {{"count", std::to_string(total.rays.invalid_samples)}});
  return image;
}

}  // namespace envgrid
