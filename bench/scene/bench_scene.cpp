// bench_scene: the scene scale curve of issue 14 (docs/BENCHMARKS.md, "7. Scene scale curve"):
// K instances of a few baked objects scattered over a ground region, rendered by the CPU scene
// renderer with SceneLod (budget off and on) and at the finest level, and by Embree with
// instancing of the source meshes (one BLAS per mesh and LOD step, one instance geometry per
// instance, a TLAS) at full detail and with each instance at the meshoptimizer chain step its
// screen-space error picks; same cameras, same shading (runtime::Shader). One process per K
// (scripts/bench runs it once per K with --append), so the process peak RSS is that K's.
//
// Usage: bench_scene --object NAME MESH SVO [--object ...] --count K --out FILE.csv [--append]
//                    [--width W] [--height H] [--repeats R] [--frames F] [--warmup N]
//                    [--budget-voxels N] [--seed S] [--threads T] [--quick]
//
// Scatter rule (deterministic, no std:: distributions, so the same on every standard library):
//  - Object k is normalised to a unit footprint: its mesh bounds (the .svo header bounds) are
//    moved so that the box's centre in x and z and its bottom (min y, the objects are +y up) lie
//    at the origin, and scaled by 1 / (largest extent).
//  - Instance i (0 .. K-1) takes object i mod (number of objects) and cell i of a g x g grid,
//    g = ceil(sqrt(K)), of cells 3 x 3 units (region side 3 g: the density is the same for every
//    K): column i mod g, row i / g; x = (column + 0.5 + jx) * 3 - 1.5 g, z = (row + 0.5 + jz) * 3
//    with jitters jx, jz in [-0.25, 0.25), yaw in [0, 360) degrees about +y and a uniform scale
//    in [0.75, 1.25), the four numbers drawn in that order from splitmix64(seed, i) (uniform
//    doubles from the top 53 bits). World transform: translate(x, 0, z) * rotY(yaw) *
//    scale(s) * normalisation. User id = i + 1.
// Cameras: fov 50 degrees, W x H (default 1280x720); the fixed camera at (0, 2.5, -3) looking at
// (0, 0.3, 3) (elevated at the near edge of the field, looking over it); the fly-over moves the
// eye linearly by (1.5, 0.5, 4) over F frames (frame 0 = the fixed camera) with the same view
// direction.
//
// Methods (rows of the CSV, per view "fixed" and "flyover"):
//  svo_target  SceneLod, policy screen-error (1 px), no budget: each instance at its target.
//  svo_budget  SceneLod with budget_voxels (default 65,536 x W*H / (1280*720)).
//  svo_finest  every instance at its finest level (no LOD).
//  svo_uniform (fixed view only) svo_target's lambdas less one offset for every instance, the
//              offset bisected until the voxels drawn are within 2% of svo_budget's: the
//              budget's distribution against a uniform coarsening of the same cost.
//  embree_full Embree, every instance on the full mesh (the PSNR reference of every row).
//  embree_lod  Embree, each instance on the chain step reference::selectLod picks for the camera
//              seen in the instance's space (SceneLod::objectCamera), pixel target 1 px.
// Timing: fixed view: SceneLod is iterated (evaluate + render) until the lambdas stop changing
// (at most --warmup frames), then the render with those lambdas is repeated R times: median.
// Fly-over: one evaluate + render per frame (the controllers continue from the fixed view):
// median of the frames. frame_ms is the render call alone; eval_ms (SceneLod::evaluate) and
// build_ms (embree_lod: the TLAS rebuilt for the camera's steps) are separate columns.
// PSNR: sRGB8, runtime::psnrSrgb, against embree_full of the same camera; on the fly-over the
// PSNR of the mean MSE over the frames (empty frames have MSE 0 and count).
// Memory: `bytes` = svo: the objects' file bytes (shared by all instances) + K instance records;
// embree: what Embree allocated for the BLASes and the TLAS (device memory monitor) + the
// triangle data in the mesh LOD layout (mesh_lod.h) of the steps that method uses.
// process_peak_rss_mib: VmHWM of this process (everything above, all methods, the LOD chain).
#include "svo/bake/import.h"
#include "svo/bake/voxelize.h"
#include "svo/reference/mesh_lod.h"
#include "svo/runtime/image_metrics.h"
#include "svo/runtime/scene.h"
#include "svo/runtime/scene_lod.h"
#include "svo/runtime/shading.h"
#include "svo/runtime/tiles.h"

#include <embree3/rtcore.h>
#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>
#include <glm/matrix.hpp>
#include <tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <sys/stat.h>
#include <vector>

using namespace svo;

namespace {

constexpr const char* kUsage =
    "usage: bench_scene --object NAME MESH SVO [--object ...] --count K --out FILE.csv [--append]\n"
    "                   [--width W] [--height H] [--repeats R] [--frames F] [--warmup N]\n"
    "                   [--budget-voxels N] [--seed S] [--threads T] [--quick]\n"
    "Renders K scattered instances with the CPU scene renderer (SceneLod budget off/on, finest)\n"
    "and Embree instancing (full detail, mesh LOD chain) from a fixed camera and a fly-over;\n"
    "one CSV row per view and method (docs/BENCHMARKS.md, section 7). Defaults: 1280x720,\n"
    "5 repeats, 16 fly-over frames, 16 warm-up frames, budget 65536 voxels at 1280x720\n(scaled with the pixel count), seed 14.\n"
    "--quick: 160x90, 1 repeat, 3 frames, 3 warm-up frames.\n";

double nowMs() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::string fmt(double v) {
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  if (std::isnan(v)) return "nan";
  char b[64];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

double peakRssMib() {
  FILE* f = std::fopen("/proc/self/status", "r");
  if (!f) return 0.0;
  char line[256];
  double kb = 0.0;
  while (std::fgets(line, sizeof line, f))
    if (std::strncmp(line, "VmHWM:", 6) == 0) kb = std::atof(line + 6);
  std::fclose(f);
  return kb / 1024.0;
}

// splitmix64 of (seed, index, draw): a fixed sequence independent of the standard library.
std::uint64_t splitmix(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}
double uniform01(std::uint64_t seed, std::uint64_t i, std::uint64_t draw) {
  const std::uint64_t h = splitmix(splitmix(splitmix(seed) ^ i) ^ draw);
  return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0);
}

// MSE of the sRGB8 colours on [0,1] values (PSNR = 10 log10(1 / MSE), as runtime::psnrSrgb).
double mseSrgb(const runtime::Frame& a, const runtime::Frame& b) {
  double s = 0.0;
  for (std::size_t i = 0; i < a.color.size(); ++i) {
    const double d = (static_cast<double>(a.color[i]) - static_cast<double>(b.color[i])) / 255.0;
    s += d * d;
  }
  return a.color.empty() ? 0.0 : s / static_cast<double>(a.color.size());
}
double psnrOfMse(double mse) { return mse > 0.0 ? 10.0 * std::log10(1.0 / mse) : std::numeric_limits<double>::infinity(); }

// ---- Embree with instancing ------------------------------------------------------------------
std::atomic<long long> gEmbreeBytes{0};
bool embreeMonitor(void*, ssize_t bytes, bool) {
  gEmbreeBytes.fetch_add(static_cast<long long>(bytes), std::memory_order_relaxed);
  return true;
}

// One BLAS: the parts of a bake::Scene as triangle geometries, geomID = part index.
RTCScene buildBlas(RTCDevice dev, const bake::Scene& sc) {
  RTCScene s = rtcNewScene(dev);
  rtcSetSceneFlags(s, RTC_SCENE_FLAG_ROBUST);  // as svo/reference's MeshReference
  for (std::size_t pi = 0; pi < sc.parts.size(); ++pi) {
    const bake::MeshPart& p = sc.parts[pi];
    if (p.triangles.empty()) continue;
    RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                          3 * sizeof(float), p.positions.size()));
    auto* idx = static_cast<unsigned*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                               3 * sizeof(unsigned), p.triangles.size()));
    for (std::size_t i = 0; i < p.positions.size(); ++i)
      for (std::size_t a = 0; a < 3; ++a) v[3 * i + a] = p.positions[i][a];
    for (std::size_t i = 0; i < p.triangles.size(); ++i)
      for (std::size_t a = 0; a < 3; ++a) idx[3 * i + a] = p.triangles[i][a];
    rtcCommitGeometry(g);
    rtcAttachGeometryByID(s, g, static_cast<unsigned>(pi));
    rtcReleaseGeometry(g);
  }
  rtcCommitScene(s);
  return s;
}

struct Object {
  std::string name, meshPath, svoPath;
  std::vector<reference::MeshLod> chain;  // chain[0] = the source mesh
  std::vector<RTCScene> blas;             // per chain step (built on first use)
  std::vector<double> blasBytes;          // Embree's allocations for each BLAS
  runtime::Bounds bounds;                 // mesh bounds (object space)
  std::shared_ptr<const runtime::SvoObject> svo;
  runtime::Transform normalise;
};

struct EmbreeInstance {
  std::uint32_t object = 0;
  runtime::Transform to_world, to_object;
  glm::mat3 normal_matrix{1.0f};  // inverse transpose of the linear part
};

// Renders the TLAS (instance i = geometry i) with the SVO renderers' image model: the ray of
// CameraBasis::rayDirection from the eye, the hit's attributes by the voxelizer's rule in the
// object's space, the normal to world by the inverse transpose, runtime::Shader.
void renderEmbree(RTCScene tlas, const std::vector<Object>& objects, const std::vector<EmbreeInstance>& inst,
                  const std::vector<std::uint32_t>& step, const runtime::Camera& cam, runtime::Frame* frame) {
  const runtime::CameraBasis basis = runtime::cameraBasis(cam);
  const std::uint32_t W = cam.width, H = cam.height;
  runtime::prepareFrame(W, H, false, false, frame);
  const runtime::Shading shading{};
  const runtime::Shader shader(shading, basis);
  std::atomic<std::uint64_t> covered{0};
  runtime::forEachTile(W, H, 0, [&](std::uint32_t x0, std::uint32_t y0, std::uint32_t x1, std::uint32_t y1) {
    std::uint64_t c = 0;
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    for (std::uint32_t y = y0; y < y1; ++y)
      for (std::uint32_t x = x0; x < x1; ++x) {
        const std::size_t p = static_cast<std::size_t>(y) * W + x;
        const glm::vec3 d = basis.rayDirection(x, y);
        RTCRayHit rh;
        rh.ray.org_x = basis.eye.x;
        rh.ray.org_y = basis.eye.y;
        rh.ray.org_z = basis.eye.z;
        rh.ray.dir_x = d.x;
        rh.ray.dir_y = d.y;
        rh.ray.dir_z = d.z;
        rh.ray.tnear = 0.0f;
        rh.ray.tfar = std::numeric_limits<float>::infinity();
        rh.ray.mask = ~0u;
        rh.ray.flags = 0;
        rh.ray.time = 0.0f;
        rh.ray.id = 0;
        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
        rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
        rtcIntersect1(tlas, &ctx, &rh);
        if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;  // background 0 (prepareFrame)
        ++c;
        const EmbreeInstance& in = inst[rh.hit.instID[0]];
        const bake::Scene& sc = objects[in.object].chain[step[rh.hit.instID[0]]].scene;
        const std::size_t part = rh.hit.geomID;
        const std::uint32_t tri = rh.hit.primID;
        const auto& t = sc.parts[part].triangles[tri];
        auto vtx = [&](std::uint32_t k) {
          const auto& q = sc.parts[part].positions[k];
          return bake::geom::Vec3d{q[0], q[1], q[2]};
        };
        const bake::geom::Vec3d bary{1.0 - static_cast<double>(rh.hit.u) - static_cast<double>(rh.hit.v),
                                     static_cast<double>(rh.hit.u), static_cast<double>(rh.hit.v)};
        std::array<float, 3> lin, nrm;
        bake::geom::surfaceAttributes(sc, part, tri, bary, vtx(t[0]), vtx(t[1]), vtx(t[2]), &lin, &nrm);
        glm::vec3 n = in.normal_matrix * glm::vec3(nrm[0], nrm[1], nrm[2]);
        const float len = glm::length(n);
        if (len > 0.0f) n /= len;
        glm::vec3 base;
        for (int ch = 0; ch < 3; ++ch)
          base[ch] = static_cast<float>(bake::geom::linearToSrgb8(lin[static_cast<std::size_t>(ch)])) * (1.0f / 255.0f);
        shader.shade(base, n, d, &frame->color[3 * p]);
        frame->coverage[p] = 1;
      }
    covered.fetch_add(c, std::memory_order_relaxed);
  });
  frame->stats = runtime::FrameStats{};
  frame->stats.rays = static_cast<std::uint64_t>(W) * H;
  frame->stats.pixels_covered = covered.load();
}

// The TLAS of `inst` on the BLASes of `step` (built on first use, their Embree bytes recorded);
// *tlasBytes: what Embree allocated for the TLAS itself.
RTCScene buildTlas(RTCDevice dev, std::vector<Object>& objects, const std::vector<EmbreeInstance>& inst,
                   const std::vector<std::uint32_t>& step, double* tlasBytes) {
  const long long start = gEmbreeBytes.load();
  double blasNew = 0.0;
  RTCScene tlas = rtcNewScene(dev);
  for (std::size_t i = 0; i < inst.size(); ++i) {
    Object& o = objects[inst[i].object];
    RTCScene& b = o.blas[step[i]];
    if (!b) {
      const long long b0 = gEmbreeBytes.load();
      b = buildBlas(dev, o.chain[step[i]].scene);
      o.blasBytes[step[i]] = static_cast<double>(gEmbreeBytes.load() - b0);
      blasNew += o.blasBytes[step[i]];
    }
    RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_INSTANCE);
    rtcSetGeometryInstancedScene(g, b);
    rtcSetGeometryTimeStepCount(g, 1);
    rtcSetGeometryTransform(g, 0, RTC_FORMAT_FLOAT4X4_COLUMN_MAJOR, inst[i].to_world.m);
    rtcCommitGeometry(g);
    rtcAttachGeometryByID(tlas, g, static_cast<unsigned>(i));
    rtcReleaseGeometry(g);
  }
  rtcCommitScene(tlas);
  *tlasBytes = static_cast<double>(gEmbreeBytes.load() - start) - blasNew;
  return tlas;
}

struct Row {
  std::string view, method;
  std::uint32_t frames = 0;
  double frame_ms = 0, eval_ms = 0, build_ms = 0;
  double voxels = 0, triangles = 0, pixels = 0, mse = 0, lambda = 0;
  double bytes = 0;
  double visible = 0;
};

}  // namespace

int main(int argc, char** argv) {
  std::vector<Object> objects;
  std::string out;
  std::uint32_t K = 0, W = 1280, H = 720, repeats = 5, frames = 16, warmup = 16, threads = 0;
  std::uint64_t budget = 0, seed = 14;
  bool append = false, quick = false, haveW = false, haveH = false, haveR = false, haveF = false, haveWarm = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> const char* { return i + 1 < argc ? argv[++i] : nullptr; };
    auto num = [&](std::uint64_t lo, std::uint64_t hi) -> std::uint64_t {
      const char* v = next();
      char* end = nullptr;
      const unsigned long long x = v ? std::strtoull(v, &end, 10) : 0;
      if (!v || *end != '\0' || x < lo || x > hi) {
        std::fprintf(stderr, "bench_scene error: %s needs an integer %llu..%llu\n", a.c_str(),
                     static_cast<unsigned long long>(lo), static_cast<unsigned long long>(hi));
        std::exit(1);
      }
      return x;
    };
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (a == "--object") {
      if (i + 3 >= argc) return std::fputs("bench_scene error: --object needs NAME MESH SVO\n", stderr), 1;
      Object o;
      o.name = argv[++i];
      o.meshPath = argv[++i];
      o.svoPath = argv[++i];
      objects.push_back(std::move(o));
    } else if (a == "--count") {
      K = static_cast<std::uint32_t>(num(1, 1u << 20));
    } else if (a == "--out") {
      const char* v = next();
      if (!v) return std::fputs(kUsage, stderr), 1;
      out = v;
    } else if (a == "--append") {
      append = true;
    } else if (a == "--width") {
      W = static_cast<std::uint32_t>(num(16, 8192));
      haveW = true;
    } else if (a == "--height") {
      H = static_cast<std::uint32_t>(num(16, 8192));
      haveH = true;
    } else if (a == "--repeats") {
      repeats = static_cast<std::uint32_t>(num(1, 100));
      haveR = true;
    } else if (a == "--frames") {
      frames = static_cast<std::uint32_t>(num(1, 1000));
      haveF = true;
    } else if (a == "--warmup") {
      warmup = static_cast<std::uint32_t>(num(1, 1000));
      haveWarm = true;
    } else if (a == "--budget-voxels") {
      budget = num(1, 1ull << 40);
    } else if (a == "--seed") {
      seed = num(0, ~0ull);
    } else if (a == "--threads") {
      threads = static_cast<std::uint32_t>(num(0, 1024));
    } else if (a == "--quick") {
      quick = true;
    } else {
      std::fprintf(stderr, "bench_scene error: unknown argument '%s'\n%s", a.c_str(), kUsage);
      return 1;
    }
  }
  if (objects.empty() || K == 0 || out.empty()) return std::fputs(kUsage, stderr), 1;
  if (quick) {
    if (!haveW) W = 160;
    if (!haveH) H = 90;
    if (!haveR) repeats = 1;
    if (!haveF) frames = 3;
    if (!haveWarm) warmup = 3;
  }
  // 65,536 voxels at 1280x720 (it binds from K = 256 on in the default scene: K = 16 draws about
  // 50,000 at its targets), scaled with the pixel count at other sizes.
  if (budget == 0)
    budget = std::max<std::uint64_t>(1, static_cast<std::uint64_t>(65536.0 * W * H / (1280.0 * 720.0)));

  tbb::task_arena arena(threads == 0 ? tbb::task_arena::automatic : static_cast<int>(threads));
  int rc = 0;
  arena.execute([&] {
    // ---- Objects: the source mesh, its LOD chain, the baked .svo ---------------------------------
    for (Object& o : objects) {
      bake::Scene scene;
      if (bake::Error e = bake::importScene(o.meshPath, &scene)) {
        std::fprintf(stderr, "bench_scene error: %s\n", e.message.c_str());
        rc = 2;
        return;
      }
      if (bake::Error e = reference::buildLodChain(scene, reference::MeshLodOptions{}, &o.chain)) {
        std::fprintf(stderr, "bench_scene error: %s: %s\n", o.meshPath.c_str(), e.message.c_str());
        rc = 3;
        return;
      }
      o.blas.assign(o.chain.size(), nullptr);
      o.blasBytes.assign(o.chain.size(), 0.0);
      auto svo = std::make_shared<runtime::SvoObject>();
      if (runtime::Error e = runtime::SvoObject::open(o.svoPath, svo.get(), true)) {
        std::fprintf(stderr, "bench_scene error: %s\n", e.message.c_str());
        rc = 2;
        return;
      }
      o.svo = svo;
      o.bounds = svo->bounds();  // = the mesh's bounds (the bake writes them into the header)
      const glm::vec3 lo = o.bounds.min, hi = o.bounds.max, ext = hi - lo;
      const float s = 1.0f / std::max({ext.x, ext.y, ext.z, 1e-30f});
      o.normalise = runtime::Transform::scale(s, s, s) *
                    runtime::Transform::translation(-0.5f * (lo.x + hi.x), -lo.y, -0.5f * (lo.z + hi.z));
    }

    // ---- The scatter (header comment) --------------------------------------------------------
    runtime::Scene scene;
    std::vector<runtime::ObjectHandle> handles;
    for (const Object& o : objects) {
      runtime::ObjectHandle h = runtime::kInvalidHandle;
      if (runtime::Error e = scene.addObject(o.svo, &h)) {
        std::fprintf(stderr, "bench_scene error: %s\n", e.message.c_str());
        rc = 4;
        return;
      }
      handles.push_back(h);
    }
    const std::uint32_t g = static_cast<std::uint32_t>(std::ceil(std::sqrt(static_cast<double>(K)) - 1e-9));
    const double cell = 3.0;
    std::vector<EmbreeInstance> inst(K);
    for (std::uint32_t i = 0; i < K; ++i) {
      const double jx = uniform01(seed, i, 0) * 0.5 - 0.25, jz = uniform01(seed, i, 1) * 0.5 - 0.25;
      const double yaw = uniform01(seed, i, 2) * 360.0, sc = 0.75 + 0.5 * uniform01(seed, i, 3);
      const double x = ((i % g) + 0.5 + jx) * cell - 0.5 * cell * g, z = ((i / g) + 0.5 + jz) * cell;
      EmbreeInstance& e = inst[i];
      e.object = i % static_cast<std::uint32_t>(objects.size());
      const float s = static_cast<float>(sc);
      e.to_world = runtime::Transform::translation(static_cast<float>(x), 0.0f, static_cast<float>(z)) *
                   runtime::Transform::rotation(static_cast<float>(yaw), 0.0f, 1.0f, 0.0f) *
                   runtime::Transform::scale(s, s, s) * objects[e.object].normalise;
      e.to_object = e.to_world.inverse();
      glm::mat3 m;
      for (int c = 0; c < 3; ++c)
        for (int r = 0; r < 3; ++r) m[c][r] = e.to_world.m[4 * c + r];
      e.normal_matrix = glm::transpose(glm::inverse(m));
      runtime::InstanceHandle h = runtime::kInvalidHandle;
      if (runtime::Error err = scene.addInstance(handles[e.object], e.to_world, i + 1, &h)) {
        std::fprintf(stderr, "bench_scene error: instance %u: %s\n", i, err.message.c_str());
        rc = 4;
        return;
      }
    }

    // ---- Cameras ----------------------------------------------------------------------------------
    runtime::Camera fixed;
    fixed.eye = {0.0, 2.5, -3.0};
    fixed.target = {0.0, 0.3, 3.0};
    fixed.up = {0.0, 1.0, 0.0};
    fixed.fov_deg = 50.0;
    fixed.width = W;
    fixed.height = H;
    auto flyCamera = [&](std::uint32_t f) {
      const double t = frames > 1 ? static_cast<double>(f) / (frames - 1) : 0.0;
      runtime::Camera c = fixed;
      const glm::dvec3 move = glm::dvec3(1.5, 0.5, 4.0) * t;
      c.eye += move;
      c.target += move;
      return c;
    };

    // ---- Embree: BLAS per (object, step), TLAS per camera for the LOD chain ------------------------
    RTCDevice dev = rtcNewDevice(nullptr);
    if (!dev) {
      std::fprintf(stderr, "bench_scene error: Embree: cannot create a device\n");
      rc = 4;
      return;
    }
    rtcSetDeviceMemoryMonitorFunction(dev, embreeMonitor, nullptr);
    const std::vector<std::uint32_t> step0(K, 0);
    double fullTlasBytes = 0.0;
    RTCScene fullTlas = buildTlas(dev, objects, inst, step0, &fullTlasBytes);
    // embree_full: the step-0 BLASes, the TLAS and the source triangles (mesh_lod.h layout).
    double fullBytes = fullTlasBytes;
    for (const Object& o : objects) fullBytes += o.blasBytes[0] + static_cast<double>(o.chain[0].bytes());
    auto lodSteps = [&](const runtime::Camera& cam) {
      std::vector<std::uint32_t> st(K);
      for (std::uint32_t i = 0; i < K; ++i) {
        const runtime::Camera oc = runtime::SceneLod::objectCamera(cam, inst[i].to_object);
        st[i] = static_cast<std::uint32_t>(reference::selectLod(objects[inst[i].object].chain, oc, objects[inst[i].object].bounds));
      }
      return st;
    };
    auto triangleCount = [&](const std::vector<std::uint32_t>& st) {
      double t = 0.0;
      for (std::uint32_t i = 0; i < K; ++i) t += static_cast<double>(objects[inst[i].object].chain[st[i]].triangles);
      return t;
    };

    // ---- SVO: SceneLod and the scene renderer ------------------------------------------------------
    auto renderer = runtime::makeCpuSceneRenderer();
    runtime::SceneLodParams off;
    off.lod.policy = runtime::LodPolicy::ScreenError;
    runtime::SceneLodParams on = off;
    on.budget_voxels = budget;
    struct Lod {
      const char* method;
      runtime::SceneLod lod;
      std::vector<double> lambdas;
      runtime::SceneStats prev;
      bool havePrev = false;
      runtime::Frame frame;
      double evalMs = 0.0;
      Lod(const char* m, const runtime::SceneLodParams& p) : method(m), lod(p) {}
    };
    Lod lods[2] = {{"svo_target", off}, {"svo_budget", on}};
    for (Lod& l : lods)
      if (!l.lod.error().empty()) {
        std::fprintf(stderr, "bench_scene error: SceneLod: %s\n", l.lod.error().c_str());
        rc = 4;
        return;
      }
    std::string failure;
    auto renderSvo = [&](const runtime::Camera& cam, const std::vector<double>& lambdas, double base,
                         runtime::Frame* frame, runtime::SceneStats* st) {
      runtime::SceneRenderOptions o;
      o.base.lambda = base;
      o.lambdas = lambdas;
      const double t0 = nowMs();
      if (runtime::Error e = runtime::renderSceneToFrame(*renderer, scene, runtime::cameraBasis(cam), o, frame, st))
        failure = "render: " + e.message;
      return nowMs() - t0;
    };
    auto evaluate = [&](Lod& l, const runtime::Camera& cam) {
      runtime::SceneLodStats ls;
      const double t0 = nowMs();
      if (runtime::Error e = l.lod.evaluate(scene, cam, l.havePrev ? &l.prev : nullptr, &l.lambdas, &ls,
                                            l.havePrev ? &l.frame : nullptr))
        failure = std::string(l.method) + ": evaluate: " + e.message;
      l.evalMs = nowMs() - t0;
    };
    auto voxels = [](const runtime::SceneStats& st) {
      double v = 0.0;
      for (const runtime::InstanceStats& is : st.instances) v += static_cast<double>(is.voxels_drawn);
      return v;
    };
    auto meanLambda = [](const runtime::SceneStats& st) {
      double s = 0.0, n = 0.0;
      for (const runtime::InstanceStats& is : st.instances)
        if (!is.culled) s += is.lambda, n += 1.0;
      return n > 0 ? s / n : 0.0;
    };
    double svoBytes = static_cast<double>(K) * sizeof(runtime::InstanceRecord);
    for (const Object& o : objects) svoBytes += static_cast<double>(o.svo->fileBytes());

    std::vector<Row> rows;
    // ---- Fixed view ---------------------------------------------------------------------------------
    runtime::Frame ref;
    {
      std::vector<double> ms;
      for (std::uint32_t r = 0; r < repeats; ++r) {
        const double t0 = nowMs();
        renderEmbree(fullTlas, objects, inst, step0, fixed, &ref);
        ms.push_back(nowMs() - t0);
      }
      Row row{"fixed", "embree_full", repeats, median(ms)};
      row.triangles = triangleCount(step0);
      row.pixels = static_cast<double>(ref.stats.pixels_covered);
      row.bytes = fullBytes;
      rows.push_back(row);
    }
    std::vector<std::uint32_t> usedStep(objects.size() * 64, 0);  // (object, step) used by embree_lod
    auto markUsed = [&](const std::vector<std::uint32_t>& st) {
      for (std::uint32_t i = 0; i < K; ++i) usedStep[inst[i].object * 64 + std::min<std::uint32_t>(st[i], 63)] = 1;
    };
    double lodTlasBytes = 0.0;  // the largest TLAS of embree_lod
    auto lodRow = [&](const runtime::Camera& cam, runtime::Frame* f, double* buildMs, std::vector<std::uint32_t>* stOut) {
      const std::vector<std::uint32_t> st = lodSteps(cam);
      markUsed(st);
      const double t0 = nowMs();
      double tb = 0.0;
      RTCScene tlas = buildTlas(dev, objects, inst, st, &tb);
      *buildMs = nowMs() - t0;
      lodTlasBytes = std::max(lodTlasBytes, tb);
      std::vector<double> ms;
      const std::uint32_t n = stOut ? repeats : 1;
      for (std::uint32_t r = 0; r < n; ++r) {
        const double t1 = nowMs();
        renderEmbree(tlas, objects, inst, st, cam, f);
        ms.push_back(nowMs() - t1);
      }
      rtcReleaseScene(tlas);
      if (stOut) *stOut = st;
      return median(ms);
    };
    auto lodBytes = [&]() {
      // Every step some instance used on some camera: its triangles and its BLAS; plus the
      // largest TLAS.
      double b = lodTlasBytes;
      for (std::size_t o = 0; o < objects.size(); ++o)
        for (std::size_t s = 0; s < objects[o].chain.size() && s < 64; ++s)
          if (usedStep[o * 64 + s]) b += static_cast<double>(objects[o].chain[s].bytes()) + objects[o].blasBytes[s];
      return b;
    };
    {
      runtime::Frame f;
      double build = 0.0;
      std::vector<std::uint32_t> st;
      Row row{"fixed", "embree_lod", repeats, lodRow(fixed, &f, &build, &st)};
      row.build_ms = build;
      row.triangles = triangleCount(st);
      row.pixels = static_cast<double>(f.stats.pixels_covered);
      row.mse = mseSrgb(f, ref);
      double ls = 0.0;
      for (std::uint32_t s : st) ls += s;
      row.lambda = ls / K;  // mean chain step
      rows.push_back(row);
    }
    // A fixed-view row of an SVO method from its render times, statistics and frame.
    auto svoRow = [&](const char* method, const std::vector<double>& ms, const runtime::SceneStats& st,
                      const runtime::Frame& f) {
      Row row{"fixed", method, repeats, median(ms)};
      row.voxels = voxels(st);
      row.pixels = static_cast<double>(st.total.pixels_covered);
      row.mse = mseSrgb(f, ref);
      row.lambda = meanLambda(st);
      row.bytes = svoBytes;
      row.visible = st.visible_instances;
      return row;
    };
    for (Lod& l : lods) {
      // Warm-up: evaluate + render until the lambdas stop changing.
      std::uint32_t n = 0;
      std::vector<double> last;
      for (; n < warmup; ++n) {
        evaluate(l, fixed);
        if (!failure.empty()) break;
        renderSvo(fixed, l.lambdas, 0.0, &l.frame, &l.prev);
        l.havePrev = true;
        if (!failure.empty() || l.lambdas == last) break;
        last = l.lambdas;
      }
      if (!failure.empty()) break;
      std::vector<double> ms;
      runtime::SceneStats st;
      for (std::uint32_t r = 0; r < repeats; ++r) ms.push_back(renderSvo(fixed, l.lambdas, 0.0, &l.frame, &st));
      Row row = svoRow(l.method, ms, st, l.frame);
      row.eval_ms = l.evalMs;
      rows.push_back(row);
      std::fprintf(stderr, "bench_scene: K=%u %s: %u warm-up frames\n", K, l.method, n + 1);
      l.prev = st;
    }
    if (failure.empty()) {
      runtime::Frame f;
      runtime::SceneStats st;
      std::vector<double> ms;
      for (std::uint32_t r = 0; r < repeats; ++r) ms.push_back(renderSvo(fixed, {}, 1e9, &f, &st));
      rows.push_back(svoRow("svo_finest", ms, st, f));
    }
    if (failure.empty()) {
      // svo_uniform: the budget's alternative at the same voxel count, one lambda offset for
      // every instance: the targets' lambdas (svo_target) less delta, clamped at 0, delta
      // bisected until the voxels drawn are within 2% of svo_budget's (at most 16 renders). The
      // budget's distribution is worth keeping where its PSNR is at least this one's.
      double want = 0.0;
      for (const Row& r : rows)
        if (r.method == "svo_budget") want = r.voxels;
      const std::vector<double>& target = lods[0].lambdas;
      double lo = 0.0, hi = 0.0;
      for (double t : target) hi = std::max(hi, t);
      std::vector<double> lam(target.size());
      runtime::Frame f;
      runtime::SceneStats st;
      auto at = [&](double delta) {
        for (std::size_t i = 0; i < lam.size(); ++i) lam[i] = std::max(0.0, target[i] - delta);
        renderSvo(fixed, lam, 0.0, &f, &st);
        return voxels(st);
      };
      double delta = 0.0, got = at(0.0);
      for (int it = 0; it < 16 && failure.empty() && std::fabs(got - want) > 0.02 * want; ++it) {
        delta = 0.5 * (lo + hi);
        got = at(delta);
        if (got > want) lo = delta;
        else hi = delta;
      }
      std::vector<double> ms;
      for (std::uint32_t r = 0; r < repeats && failure.empty(); ++r) ms.push_back(renderSvo(fixed, lam, 0.0, &f, &st));
      rows.push_back(svoRow("svo_uniform", ms, st, f));
      std::fprintf(stderr, "bench_scene: K=%u svo_uniform: offset %.3f levels\n", K, delta);
    }
    if (!failure.empty()) {
      std::fprintf(stderr, "bench_scene error: %s\n", failure.c_str());
      rc = 4;
      return;
    }

    // ---- Fly-over ------------------------------------------------------------------------------
    struct Acc {
      std::vector<double> ms, eval, build;
      double voxels = 0, tris = 0, pixels = 0, mse = 0, lambda = 0, visible = 0;
    };
    Acc acc[5];  // embree_full, embree_lod, svo_target, svo_budget, svo_finest
    for (std::uint32_t fr = 0; fr < frames && failure.empty(); ++fr) {
      const runtime::Camera cam = flyCamera(fr);
      double t0 = nowMs();
      renderEmbree(fullTlas, objects, inst, step0, cam, &ref);
      acc[0].ms.push_back(nowMs() - t0);
      acc[0].tris += triangleCount(step0);
      acc[0].pixels += static_cast<double>(ref.stats.pixels_covered);
      runtime::Frame f;
      double build = 0.0;
      std::vector<std::uint32_t> st;
      acc[1].ms.push_back(lodRow(cam, &f, &build, nullptr));
      acc[1].build.push_back(build);
      st = lodSteps(cam);
      acc[1].tris += triangleCount(st);
      acc[1].pixels += static_cast<double>(f.stats.pixels_covered);
      acc[1].mse += mseSrgb(f, ref);
      double ls = 0.0;
      for (std::uint32_t x : st) ls += x;
      acc[1].lambda += ls / K;
      for (int k = 0; k < 2 && failure.empty(); ++k) {
        Lod& l = lods[k];
        evaluate(l, cam);
        if (!failure.empty()) break;
        runtime::SceneStats ss;
        acc[2 + k].ms.push_back(renderSvo(cam, l.lambdas, 0.0, &l.frame, &ss));
        acc[2 + k].eval.push_back(l.evalMs);
        l.prev = ss;
        acc[2 + k].voxels += voxels(ss);
        acc[2 + k].pixels += static_cast<double>(ss.total.pixels_covered);
        acc[2 + k].mse += mseSrgb(l.frame, ref);
        acc[2 + k].lambda += meanLambda(ss);
        acc[2 + k].visible += ss.visible_instances;
      }
      runtime::SceneStats ss;
      acc[4].ms.push_back(renderSvo(cam, {}, 1e9, &f, &ss));
      acc[4].voxels += voxels(ss);
      acc[4].pixels += static_cast<double>(ss.total.pixels_covered);
      acc[4].mse += mseSrgb(f, ref);
      acc[4].lambda += meanLambda(ss);
      acc[4].visible += ss.visible_instances;
    }
    if (!failure.empty()) {
      std::fprintf(stderr, "bench_scene error: %s\n", failure.c_str());
      rc = 4;
      return;
    }
    const char* names[5] = {"embree_full", "embree_lod", "svo_target", "svo_budget", "svo_finest"};
    for (int k = 0; k < 5; ++k) {
      const double n = frames;
      Row row{"flyover", names[k], frames, median(acc[k].ms), median(acc[k].eval), median(acc[k].build)};
      row.voxels = acc[k].voxels / n;
      row.triangles = acc[k].tris / n;
      row.pixels = acc[k].pixels / n;
      row.mse = acc[k].mse / n;
      row.lambda = acc[k].lambda / n;
      row.visible = acc[k].visible / n;
      row.bytes = k == 0 ? fullBytes : k == 1 ? 0.0 : svoBytes;
      rows.push_back(row);
    }
    const double lodTotal = lodBytes();
    for (Row& r : rows)
      if (r.method == "embree_lod") r.bytes = lodTotal;
    const double rss = peakRssMib();

    rtcReleaseScene(fullTlas);
    for (Object& o : objects)
      for (RTCScene s : o.blas)
        if (s) rtcReleaseScene(s);
    rtcReleaseDevice(dev);

    // ---- CSV ------------------------------------------------------------------------------------
    struct stat sb {};
    const bool exists = ::stat(out.c_str(), &sb) == 0 && sb.st_size > 0;
    FILE* f = std::fopen(out.c_str(), append ? "a" : "w");
    if (!f) {
      std::fprintf(stderr, "bench_scene error: %s: cannot write\n", out.c_str());
      rc = 2;
      return;
    }
    if (!append || !exists)
      std::fprintf(f,
                   "count,view,method,frames,frame_ms,eval_ms,build_ms,voxels_drawn,triangles,pixels_covered,"
                   "psnr_db,mse,mean_lambda_or_step,visible_instances,bytes,process_peak_rss_mib,budget_voxels,"
                   "width,height\n");
    for (const Row& r : rows)
      std::fprintf(f, "%u,%s,%s,%u,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%llu,%u,%u\n", K, r.view.c_str(),
                   r.method.c_str(), r.frames, fmt(r.frame_ms).c_str(), fmt(r.eval_ms).c_str(), fmt(r.build_ms).c_str(),
                   fmt(r.voxels).c_str(), fmt(r.triangles).c_str(), fmt(r.pixels).c_str(),
                   r.method == "embree_full" ? "" : fmt(psnrOfMse(r.mse)).c_str(),
                   r.method == "embree_full" ? "" : fmt(r.mse).c_str(), fmt(r.lambda).c_str(), fmt(r.visible).c_str(),
                   fmt(r.bytes).c_str(), fmt(rss).c_str(), static_cast<unsigned long long>(budget), W, H);
    std::fclose(f);
    std::fprintf(stderr, "bench_scene: K=%u, %zu objects, %ux%u, %u repeats, %u fly-over frames -> %s\n", K,
                 objects.size(), W, H, repeats, frames, out.c_str());
  });
  return rc;
}
