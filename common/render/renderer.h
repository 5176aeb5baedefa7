// The unit of farm work: render one rectangle of a frame (a bucket) for a scene, camera, environment
// sampler, sample count and seed. A whole frame is a loop over buckets on a pool of threads. Pixels
// depend only on (seed, pixel, sample), so any tiling, bucket order or thread count gives the same bits.
#pragma once
#include <array>
#include <atomic>
#include <functional>
#include <string>

#include "common/env/classic_env_sampler.h"
#include "common/image/image.h"
#include "common/render/path_tracer.h"
#include "common/scene/scene.h"

namespace envgrid {

enum class SamplerKind { classic, adaptive };
const char* sampler_name(SamplerKind k);

class AdaptiveEnvSampler;  // the light grid (adaptive sampling issue)

struct RenderJob {
  const Scene* scene = nullptr;
  Camera camera;
  const EnvironmentMap* env = nullptr;
  const ClassicEnvSampler* classic = nullptr;
  const AdaptiveEnvSampler* adaptive = nullptr;  // used when sampler == adaptive
  SamplerKind sampler = SamplerKind::classic;
  int width = 640, height = 480;
  int spp = 16;  // with noise_threshold > 0: the most samples a pixel's value takes
  uint64_t seed = 0;
  PathSettings path;
  // Per-pixel adaptive sampling, off at 0: every pixel traces a pilot of min_spp samples; a pixel's
  // sample count (at most spp) is sized from its neighbours' pilots so that the image's relMSE is the
  // least for its samples (see samples_for_threshold). Its value is the mean of all its samples, pilot
  // included: its own samples never decide its count, so it stays unbiased. Deterministic: the ring
  // of pilots around a bucket is traced again by the next, the same numbers.
  float noise_threshold = 0;
  int min_spp = 0;  // the pilot, and the fewest samples a value takes; 0: spp / 8, at least 8
  // With noise_threshold: the frame's mean luminance (frame_mean_luminance), which scales the floor of
  // a pilot's relative variance, so that a threshold means the same at any exposure. (The error channel
  // takes its floor from the finished image's own mean.)
  float frame_luminance = 0;
};

constexpr int kAdaptiveCheckEvery = 8;  // the automatic pilot is at least this
// The pilot's samples.
int first_check_spp(const RenderJob& job);
// The frame's mean luminance from 2 samples each at up to 4096 pixels on a regular grid, brute force
// with the classic sampler, at sample indices from spp on (which no pixel value uses): the same number
// for any thread count, so every farm worker computes the same.
float frame_mean_luminance(const RenderJob& job, int threads);
// The job's samples per second on this machine, from the same grid of pixels, with the job's own
// sampler and light cache: what a time limit sizes spp by.
double measure_samples_per_second(const RenderJob& job, int threads);
// A pixel's samples as sums: its value and the variance of that value.
struct PixelMoments {
  double sum[3] = {0, 0, 0}, squares[3] = {0, 0, 0};
  int count = 0;
  void add(const Vec3& radiance);
  int samples() const { return count; }
  double mean(int c) const { return sum[c] / count; }
  // Channel c's sample variance over the sample count: the variance of the pixel's value. Infinity
  // below 2 samples.
  double variance_of_mean(int c) const;
};
// A pixel's samples for a relative variance v per sample: sqrt(v) / threshold^2 in [least, most]. For
// a budget of samples, counts proportional to sqrt(v) give the image the least relMSE (sum of v / n);
// a pixel with v = 1 comes to a relative standard error of `threshold`, a noisier one to more.
int samples_for_threshold(double relative_variance, double threshold, int least, int most);

// Primary ray through a point of the image plane (pixel coordinates, y down).
void camera_ray(const Camera& camera, int width, int height, float px, float py, Vec3& origin, Vec3& direction);

struct BucketStats {
  RayCounters rays;
  uint64_t samples = 0;
  void add(const BucketStats& o) {
    samples += o.samples;
    rays.camera += o.rays.camera;
    rays.bounce += o.rays.bounce;
    rays.shadow += o.rays.shadow;
    rays.invalid_samples += o.rays.invalid_samples;
    rays.cache_queries += o.rays.cache_queries;
    rays.cache_hits += o.rays.cache_hits;
  }
};

// Renders bucket `rect` of the frame: returns rect.width() x rect.height() RGBA floats (A = 1), and
// its noise channels (sample counts, error estimates) into `noise` when given.
std::vector<float> render_bucket(const RenderJob& job, const PixelRect& rect, BucketStats* stats = nullptr,
                                 NoiseChannels* noise = nullptr);

// One rectangle rendered by `threads` threads (over 16 x 16 sub-rectangles): the same pixels as
// render_bucket, faster. A farm worker renders its tile this way.
// progress(done, total) counts finished sub-rectangles; it is called from the render threads.
std::vector<float> render_rect_parallel(const RenderJob& job, const PixelRect& rect, int threads,
                                        BucketStats* stats = nullptr,
                                        const std::function<void(size_t, size_t)>& progress = {},
                                        NoiseChannels* noise = nullptr);

// Splits a frame into bucket_size x bucket_size rectangles, row by row.
std::vector<PixelRect> split_into_buckets(int width, int height, int bucket_size);

struct FrameStats {
  double seconds = 0;
  size_t buckets_done = 0, buckets_total = 0;  // fewer done: interrupted (common/util/interrupt.h)
  uint64_t samples = 0, rays = 0, invalid_samples = 0;
  uint64_t cache_queries = 0, cache_hits = 0;
};

// Buckets not started once an interrupt is requested are skipped (left black, no samples): the image
// is then partial, and stats says how much of it was rendered.
// The image carries its noise channels, error included. A noise-threshold job without frame_luminance
// has it measured here first.
// progress(done_buckets, total_buckets) is called from the calling thread, at most ~10 times a second.
using ProgressFn = std::function<void(size_t, size_t)>;
Image render_frame(const RenderJob& job, int bucket_size, int threads, FrameStats* stats = nullptr,
                   const ProgressFn& progress = {});

// The frame split by where its light comes from (PathComponents: direct at the camera hit, through one
// surface, the rest), for the bench's diagnosis; the three images sum to render_frame's within rounding.
std::array<Image, PathComponents::kCount> render_frame_components(const RenderJob& job, int threads);

}  // namespace envgrid
