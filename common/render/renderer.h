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
  // Per-pixel adaptive sampling, off at 0: a pilot of min_spp samples per pixel sizes its sample count
  // so that its relative standard error comes to about the threshold (at most spp); the value is the
  // mean of samples the pilot did not include, so it stays unbiased. Everything reads the pixel's own
  // samples only: its value and sample count are the same for any tiling, thread count or farm split.
  float noise_threshold = 0;
  int min_spp = 0;  // the pilot, and the fewest samples a value takes; 0: spp / 8, at least 8
};

constexpr int kAdaptiveCheckEvery = 8;  // the automatic pilot is at least this
// The pilot's samples.
int first_check_spp(const RenderJob& job);
// A pixel's relative variance per sample from the sums of n samples and of their squares: per channel
// the sample variance over mean^2 + 1e-2 (as the bench's relMSE weighs a pixel), averaged over RGB.
double pixel_relative_variance(const double sum[3], const double squares[3], int n);
// The samples that bring a relative variance per sample to threshold^2 for the mean, in [least, most].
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

// Renders bucket `rect` of the frame: returns rect.width() x rect.height() RGBA floats (A = 1).
std::vector<float> render_bucket(const RenderJob& job, const PixelRect& rect, BucketStats* stats = nullptr);

// One rectangle rendered by `threads` threads (over 16 x 16 sub-rectangles): the same pixels as
// render_bucket, faster. A farm worker renders its tile this way.
// progress(done, total) counts finished sub-rectangles; it is called from the render threads.
std::vector<float> render_rect_parallel(const RenderJob& job, const PixelRect& rect, int threads,
                                        BucketStats* stats = nullptr,
                                        const std::function<void(size_t, size_t)>& progress = {});

// Splits a frame into bucket_size x bucket_size rectangles, row by row.
std::vector<PixelRect> split_into_buckets(int width, int height, int bucket_size);

struct FrameStats {
  double seconds = 0;
  uint64_t samples = 0, rays = 0, invalid_samples = 0;
  uint64_t cache_queries = 0, cache_hits = 0;
};

// progress(done_buckets, total_buckets) is called from the calling thread, at most ~10 times a second.
using ProgressFn = std::function<void(size_t, size_t)>;
Image render_frame(const RenderJob& job, int bucket_size, int threads, FrameStats* stats = nullptr,
                   const ProgressFn& progress = {});

// The frame split by where its light comes from (PathComponents: direct at the camera hit, through one
// surface, the rest), for the bench's diagnosis; the three images sum to render_frame's within rounding.
std::array<Image, PathComponents::kCount> render_frame_components(const RenderJob& job, int threads);

}  // namespace envgrid
