// The capture path's per-frame conversion at 1080p, one eye: the mmapped buffer of each pixel
// format to the odometry's grey image (the frame pool's stride), as the capture thread does it.
// Targets (issue 8): YUYV <= 1 ms, MJPEG <= 5 ms per frame per eye, one core.
#include <benchmark/benchmark.h>

#include <vector>

#include "core/sim/scenario.h"
#include "core/sim/simulator.h"
#include "drivers/v4l2/pixel_format.h"

namespace {

using namespace trocar;

const ImageU8& frame1080p() {
  static const StereoFrame f = [] {
    Simulator sim(loadScenario("sweep", {"duration_s=3"}));
    StereoFrame s;
    sim.renderFrame(90, s);
    return s;
  }();
  return f.left;
}

// A destination laid out as the frame pool lays out its images (rows on 64-byte boundaries).
struct PoolImage {
  std::vector<uint8_t> pixels;
  ImageU8 image;
  PoolImage(int w, int h) : pixels(static_cast<size_t>((w + 63) / 64 * 64) * h + 64) {
    image.width = w;
    image.height = h;
    image.stride = (w + 63) / 64 * 64;
    uintptr_t p = reinterpret_cast<uintptr_t>(pixels.data());
    image.data = pixels.data() + (64 - p % 64) % 64;
  }
};

// A freshly DMA'd buffer is not in the CPU's caches: rotate through 16 buffers (64 MB of
// YUYV, beyond this machine's L3) and 4 pool slots, as the driver's queue and the pool do.
void BM_RawToGrey(benchmark::State& state, PixelFormat f) {
  const ImageU8& g = frame1080p();
  constexpr int kBuffers = 16, kSlots = 4;
  std::vector<std::vector<uint8_t>> bufs(kBuffers,
                                         std::vector<uint8_t>(imageBytes(f, g.width, g.height)));
  for (auto& b : bufs) greyToFormat(f, g, b.data(), b.size());
  std::vector<PoolImage> dst;
  for (int i = 0; i < kSlots; ++i) dst.emplace_back(g.width, g.height);
  int k = 0;
  for (auto _ : state) {
    const std::vector<uint8_t>& b = bufs[static_cast<size_t>(k % kBuffers)];
    const bool ok = lumaToGrey(f, b.data(), b.size(), bytesPerLine(f, g.width), g.height, {},
                               dst[static_cast<size_t>(k % kSlots)].image);
    benchmark::DoNotOptimize(ok);
    benchmark::ClobberMemory();
    ++k;
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) *
                          static_cast<int64_t>(bufs[0].size()));
}
void BM_Yuyv1080pToGrey(benchmark::State& s) { BM_RawToGrey(s, PixelFormat::kYuyv); }
void BM_Uyvy1080pToGrey(benchmark::State& s) { BM_RawToGrey(s, PixelFormat::kUyvy); }
void BM_Nv121080pToGrey(benchmark::State& s) { BM_RawToGrey(s, PixelFormat::kNv12); }
BENCHMARK(BM_Yuyv1080pToGrey)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Uyvy1080pToGrey)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Nv121080pToGrey)->Unit(benchmark::kMillisecond);

// A colour (YCbCr 4:2:0, quality 90) JPEG of the simulated tissue, as a UVC camera sends it.
void BM_Mjpeg1080pToGrey(benchmark::State& state) {
  const ImageU8& g = frame1080p();
  std::vector<uint8_t> jpeg(imageBytes(PixelFormat::kMjpeg, g.width, g.height));
  jpeg.resize(greyToFormat(PixelFormat::kMjpeg, g, jpeg.data(), jpeg.size(), 90));
  PoolImage dst(g.width, g.height);
  MjpegDecoder dec;
  for (auto _ : state) {
    const bool ok = dec.decodeGrey(jpeg.data(), jpeg.size(), dst.image);
    benchmark::DoNotOptimize(ok);
  }
  state.counters["jpeg_kB"] = static_cast<double>(jpeg.size()) / 1024.0;
}
BENCHMARK(BM_Mjpeg1080pToGrey)->Unit(benchmark::kMillisecond);

}  // namespace
