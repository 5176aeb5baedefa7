#include "common/render/renderer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "common/lightgrid/light_grid.h"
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

void write_pixel(std::vector<float>& out, const PixelRect& r, int x, int y, const double sum[3], int n) {
  const float inv = 1.0f / float(n);
  float* px = &out[(size_t(y - r.y0) * r.width() + (x - r.x0)) * 4];
  px[0] = float(sum[0]) * inv;
  px[1] = float(sum[1]) * inv;
  px[2] = float(sum[2]) * inv;
  px[3] = 1.0f;
}

// Two stages, so that the estimate is unbiased: a pilot of first_check_spp samples (sample indices from
// spp on, which the estimate never uses) sizes the pixel's sample count from its relative variance;
// the pixel's value is then the mean of that many samples 0, 1, 2, ..., which the decision never saw.
// (Stopping once a pixel's own samples look converged darkened a sunlit interior by 1-4 %: the
// pixels that stop early are those whose rare bright paths have not come yet.) Returns the samples
// taken, pilot included, with the estimate's sum in `sum` and its count in `n`.
template <class EnvLight>
int adaptive_pixel(const RenderJob& job, const EnvLight& light, int x, int y, double sum[3], int& n,
                   RayCounters& rays) {
  const int pilot = first_check_spp(job);
  double pilot_sum[3] = {0, 0, 0}, pilot_squares[3] = {0, 0, 0};
  for (int s = 0; s < pilot; ++s) {
    const Vec3 l = trace_pixel_sample(job, light, x, y, job.spp + s, rays);
    const double v[3] = {l.x, l.y, l.z};
    for (int c = 0; c < 3; ++c) {
      pilot_sum[c] += v[c];
      pilot_squares[c] += v[c] * v[c];
    }
  }
  n = samples_for_threshold(pixel_relative_variance(pilot_sum, pilot_squares, pilot), job.noise_threshold, pilot,
                            job.spp);
  for (int s = 0; s < n; ++s) {
    const Vec3 l = trace_pixel_sample(job, light, x, y, s, rays);
    sum[0] += l.x;
    sum[1] += l.y;
    sum[2] += l.z;
  }
  return pilot + n;
}

template <class EnvLight>
void render_bucket_with(const RenderJob& job, const EnvLight& light, const PixelRect& r, std::vector<float>& out,
                        BucketStats& stats) {
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x) {
      double sum[3] = {0, 0, 0};
      int n = job.spp, taken = job.spp;
      if (job.noise_threshold > 0) {
        taken = adaptive_pixel(job, light, x, y, sum, n, stats.rays);
      } else {
        for (int s = 0; s < job.spp; ++s) {
          const Vec3 l = trace_pixel_sample(job, light, x, y, s, stats.rays);
          sum[0] += l.x;
          sum[1] += l.y;
          sum[2] += l.z;
        }
      }
      write_pixel(out, r, x, y, sum, n);
      stats.samples += uint64_t(taken);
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

double pixel_relative_variance(const double sum[3], const double squares[3], int n) {
  if (n < 2) return std::numeric_limits<double>::infinity();
  double v = 0;
  for (int c = 0; c < 3; ++c) {
    const double mean = sum[c] / n;
    const double variance = std::max(0.0, (squares[c] - n * mean * mean) / (n - 1));
    v += variance / (mean * mean + 1e-2);
  }
  return v / 3.0;
}

int samples_for_threshold(double relative_variance, double threshold, int least, int most) {
  const double wanted = relative_variance / (threshold * threshold);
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

std::vector<float> render_bucket(const RenderJob& job, const PixelRect& rect, BucketStats* stats) {
  if (!job.scene || !job.env || !job.classic)
    throw std::invalid_argument("render_bucket: job is missing scene or environment");
  if (rect.x0 < 0 || rect.y0 < 0 || rect.x1 > job.width || rect.y1 > job.height || rect.x0 >= rect.x1 ||
      rect.y0 >= rect.y1)
    throw std::invalid_argument("render_bucket: rectangle outside the frame");
  if (job.spp <= 0) throw std::invalid_argument("render_bucket: spp must be positive");
  std::vector<float> out(rect.pixel_count() * 4);
  BucketStats local;
  if (job.sampler == SamplerKind::classic) {
    render_bucket_with(job, *job.classic, rect, out, local);
  } else {
    if (!job.adaptive) throw std::invalid_argument("render_bucket: the adaptive sampler needs a learned light grid");
    render_bucket_with(job, *job.adaptive, rect, out, local);
  }
  if (stats) stats->add(local);
  return out;
}

std::vector<float> render_rect_parallel(const RenderJob& job, const PixelRect& rect, int threads, BucketStats* stats,
                                        const std::function<void(size_t, size_t)>& progress) {
  threads = resolve_threads(threads);
  auto parts = split_into_buckets(rect.width(), rect.height(), 16);
  Image local(rect.width(), rect.height());
  std::atomic<size_t> finished{0};
  std::vector<BucketStats> per_thread(static_cast<size_t>(threads));
  parallel_for(parts.size(), threads, [&](size_t i, int thread) {
    PixelRect p = parts[i];
    PixelRect abs{rect.x0 + p.x0, rect.y0 + p.y0, rect.x0 + p.x1, rect.y0 + p.y1};
    local.paste(p, render_bucket(job, abs, &per_thread[size_t(thread)]));  // parts do not overlap
    size_t f = finished.fetch_add(1) + 1;
    if (progress) progress(f, parts.size());
  });
  if (stats)
    for (const auto& s : per_thread) stats->add(s);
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

Image render_frame(const RenderJob& job, int bucket_size, int threads, FrameStats* stats, const ProgressFn& progress) {
  auto start = std::chrono::steady_clock::now();
  const auto buckets = split_into_buckets(job.width, job.height, bucket_size);
  threads = resolve_threads(threads);
  Image image(job.width, job.height);
  std::vector<BucketStats> per_thread(static_cast<size_t>(threads));
  parallel_for(
      buckets.size(), threads,
      [&](size_t i, int thread) {
        image.paste(buckets[i], render_bucket(job, buckets[i], &per_thread[size_t(thread)]));  // no overlap
      },
      progress);
  BucketStats total;
  for (const auto& s : per_thread) total.add(s);
  if (stats) {
    stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    stats->samples = total.samples;
    stats->rays = total.rays.total();
    stats->invalid_samples = total.rays.invalid_samples;
    stats->cache_queries = total.rays.cache_queries;
    stats->cache_hits = total.rays.cache_hits;
  }
  if (total.rays.invalid_samples > 0)
    log_warn("dropped non-finite path samples", {{"count", std::to_string(total.rays.invalid_samples)}});
  return image;
}

}  // namespace envgrid
