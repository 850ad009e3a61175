// bench_streaming: time to first frame and resident memory of a .svo opened coarse-first
// (StreamedObject, streaming.h) against the whole-file open (SvoObject::open, full validation),
// docs/BENCHMARKS.md "Streaming". Not a test.
//   bench_streaming FILE.svo [--mode stream|whole] [--initial-bytes B] [--width W --height H]
//                   [--runs N] [--cold]
// One JSON object per run on stdout. first_frame_ms = open (head + coarse levels read and
// validated, or the whole file mapped and fully validated) + the LOD controller's first
// evaluation + the render of the default framing camera at the lambda it returns. --cold drops
// the file's pages from the page cache before each run (posix_fadvise DONTNEED), so the reads
// come from the disk; without it they are the page cache's. peak_rss_bytes is the process's
// (run one mode per process to compare them).
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/lod.h"
#include "svo/runtime/streaming.h"

#include <fcntl.h>
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>

namespace {

using namespace svo::runtime;
using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

void dropCache(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) return;
  posix_fadvise(fd, 0, 0, POSIX_FADV_DONTNEED);
  ::close(fd);
}

int usage(const char* msg) {
  std::fprintf(stderr, "bench_streaming error: %s\nusage: bench_streaming FILE.svo [--mode stream|whole] "
               "[--initial-bytes B] [--width W --height H] [--runs N] [--cold]\n", msg);
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  std::string path, mode = "stream";
  unsigned long long initial = 1ull << 20;
  unsigned width = 640, height = 360, runs = 3;
  bool cold = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](unsigned long long* out) {
      if (i + 1 >= argc) return false;
      char* end = nullptr;
      *out = std::strtoull(argv[++i], &end, 10);
      return end != nullptr && *end == '\0';
    };
    unsigned long long v = 0;
    if (a == "--mode" && i + 1 < argc) mode = argv[++i];
    else if (a == "--initial-bytes" && value(&v)) initial = v;
    else if (a == "--width" && value(&v) && v > 0 && v <= 8192) width = static_cast<unsigned>(v);
    else if (a == "--height" && value(&v) && v > 0 && v <= 8192) height = static_cast<unsigned>(v);
    else if (a == "--runs" && value(&v) && v > 0 && v <= 100) runs = static_cast<unsigned>(v);
    else if (a == "--cold") cold = true;
    else if (!a.empty() && a[0] != '-' && path.empty()) path = a;
    else return usage(("bad argument '" + a + "'").c_str());
  }
  if (path.empty()) return usage("no input file");
  if (mode != "stream" && mode != "whole") return usage("--mode must be stream or whole");

  for (unsigned run = 0; run < runs; ++run) {
    if (cold) dropCache(path);
    const auto t0 = Clock::now();
    std::unique_ptr<StreamedObject> stream;
    SvoObject whole;
    const SvoObject* obj = nullptr;
    if (mode == "stream") {
      StreamingOptions so;
      so.initial_bytes = initial;
      so.budget_bytes = ~0ull;
      so.background = false;  // nothing but the first frame is measured
      if (Error e = StreamedObject::openFile(path, so, &stream)) {
        std::fprintf(stderr, "bench_streaming error: %s\n", e.message.c_str());
        return 2;
      }
      obj = &stream->object();
    } else {
      if (Error e = SvoObject::open(path, &whole, true)) {
        std::fprintf(stderr, "bench_streaming error: %s\n", e.message.c_str());
        return 2;
      }
      obj = &whole;
    }
    const double openMs = msSince(t0);
    Camera cam = defaultCamera(obj->bounds(), width, height, 45.0, obj->upAxis());
    LodController lod(*obj, LodParams{});
    double lambda = 0.0;
    LodStats st;
    if (Error e = lod.evaluate(cam, nullptr, &lambda, &st)) {
      std::fprintf(stderr, "bench_streaming error: LOD: %s\n", e.message.c_str());
      return 3;
    }
    CpuRenderer r;
    RenderOptions o;
    o.lambda = lambda;
    Frame f;
    if (Error e = r.render(*obj, cam, o, &f)) {
      std::fprintf(stderr, "bench_streaming error: render: %s\n", e.message.c_str());
      return 3;
    }
    const double firstMs = msSince(t0);
    rusage ru{};
    getrusage(RUSAGE_SELF, &ru);
    const std::uint32_t finest = obj->fileFinestLevel();
    const unsigned long long finestBytes = svo::format::levelBytes(obj->view(), finest);
    const unsigned long long resident = stream ? stream->residentBytes() : obj->fileBytes();
    std::printf("{\"file\": \"%s\", \"mode\": \"%s\", \"run\": %u, \"cold\": %s, \"file_bytes\": %llu, "
                "\"finest_level\": %u, \"finest_level_bytes\": %llu, \"resident_levels\": %u, \"resident_bytes\": %llu, "
                "\"open_ms\": %.3f, \"first_frame_ms\": %.3f, \"lambda\": %.3f, \"wanted\": %.3f, "
                "\"pixels_covered\": %llu, \"peak_rss_bytes\": %llu}\n",
                path.c_str(), mode.c_str(), run, cold ? "true" : "false",
                static_cast<unsigned long long>(obj->fileBytes()), finest, finestBytes, obj->levelCount(), resident,
                openMs, firstMs, lambda, st.wanted, static_cast<unsigned long long>(f.stats.pixels_covered),
                static_cast<unsigned long long>(ru.ru_maxrss) * 1024ull);
  }
  return 0;
}
