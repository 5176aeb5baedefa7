#include "common/render/renderer.h"

#include <chrono>
#include <mutex>
#include <stdexcept>
#include <thread>

#include "common/lightgrid/light_grid.h"
#include "common/util/log.h"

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
template <class EnvLight>
void render_bucket_with(const RenderJob& job, const EnvLight& light, const PixelRect& r, std::vector<float>& out,
                        BucketStats& stats) {
  const float inv_spp = 1.0f / float(job.spp);
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x) {
      double sum[3] = {0, 0, 0};
      for (int s = 0; s < job.spp; ++s) {
        PixelRng rng(job.seed, uint32_t(x), uint32_t(y), uint32_t(s));
        float jx = rng.next_float(), jy = rng.next_float();
        Vec3 o, d;
        camera_ray(job.camera, job.width, job.height, float(x) + jx, float(y) + jy, o, d);
        Vec3 l = trace_path(*job.scene, *job.env, light, job.path, o, d, rng, stats.rays);
        sum[0] += l.x; sum[1] += l.y; sum[2] += l.z;
      }
      float* px = &out[(size_t(y - r.y0) * r.width() + (x - r.x0)) * 4];
      px[0] = float(sum[0]) * inv_spp;
      px[1] = float(sum[1]) * inv_spp;
      px[2] = float(sum[2]) * inv_spp;
      px[3] = 1.0f;
    }
  stats.samples += r.pixel_count() * size_t(job.spp);
}
}  // namespace

std::vector<float> render_bucket(const RenderJob& job, const PixelRect& rect, BucketStats* stats) {
  if (!job.scene || !job.env || !job.classic) throw std::invalid_argument("render_bucket: job is missing scene or environment");
  if (rect.x0 < 0 || rect.y0 < 0 || rect.x1 > job.width || rect.y1 > job.height || rect.x0 >= rect.x1 || rect.y0 >= rect.y1)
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
  if (threads <= 0) threads = int(std::max(1u, std::thread::hardware_concurrency()));
  auto parts = split_into_buckets(rect.width(), rect.height(), 16);
  Image local(rect.width(), rect.height());
  std::atomic<size_t> next{0}, finished{0};
  std::mutex merge;
  std::exception_ptr failure;
  BucketStats total;
  auto work = [&] {
    BucketStats mine;
    try {
      for (size_t i; (i = next.fetch_add(1)) < parts.size();) {
        PixelRect p = parts[i];
        PixelRect abs{rect.x0 + p.x0, rect.y0 + p.y0, rect.x0 + p.x1, rect.y0 + p.y1};
        local.paste(p, render_bucket(job, abs, &mine));
        size_t f = finished.fetch_add(1) + 1;
        if (progress) progress(f, parts.size());
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(merge);
      failure = std::current_exception();
      next.store(parts.size());
    }
    std::lock_guard<std::mutex> lock(merge);
    total.add(mine);
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(work);
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
  if (stats) stats->add(total);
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
  if (threads <= 0) threads = int(std::max(1u, std::thread::hardware_concurrency()));
  Image image(job.width, job.height);
  std::atomic<size_t> next{0}, done{0};
  std::mutex merge;
  BucketStats total;
  std::exception_ptr failure;
  std::atomic<bool> failed{false};
  auto worker = [&] {
    BucketStats mine;
    try {
      for (size_t i; (i = next.fetch_add(1)) < buckets.size();) {
        auto px = render_bucket(job, buckets[i], &mine);
        image.paste(buckets[i], px);  // buckets do not overlap: no lock needed
        done.fetch_add(1);
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(merge);
      failure = std::current_exception();
      failed.store(true);
      next.store(buckets.size());
    }
    std::lock_guard<std::mutex> lock(merge);
    total.add(mine);
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  if (progress) {
    while (done.load() < buckets.size() && !failed.load()) {
      progress(done.load(), buckets.size());
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
  if (progress) progress(buckets.size(), buckets.size());
  if (stats) {
    stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    stats->samples = total.samples;
    stats->rays = total.rays.total();
    stats->invalid_samples = total.rays.invalid_samples;
  }
  if (total.rays.invalid_samples > 0)
    log_warn("dropped non-finite path samples", {{"count", std::to_string(total.rays.invalid_samples)}});
  return image;
}

}  // namespace envgrid
