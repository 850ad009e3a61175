// R_mesh: the Embree 3 ray tracer of a bake::Scene with the SVO renderers' image model.
#include "svo/reference/reference.h"

#include "svo/bake/import.h"
#include "svo/bake/voxelize.h"
#include "svo/runtime/shading.h"
#include "svo/runtime/tiles.h"

#include <embree3/rtcore.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace svo::reference {

using bake::Error;
using bake::ErrorCode;
using bake::geom::Vec3d;

struct MeshReference::Impl {
  bake::Scene scene;
  std::vector<std::uint64_t> firstTriangle;  // per part: triangles of the parts before it
  std::uint64_t triangles = 0;
  RTCDevice device = nullptr;
  RTCScene rtc = nullptr;
  // Of the vertices of every part with triangles (a superset of the triangles' bounds).
  glm::vec3 boundsMin{std::numeric_limits<float>::infinity()}, boundsMax{-std::numeric_limits<float>::infinity()};
  ~Impl() {
    if (rtc) rtcReleaseScene(rtc);
    if (device) rtcReleaseDevice(device);
  }
  Vec3d vertex(std::size_t part, std::uint32_t v) const {
    const auto& p = scene.parts[part].positions[v];
    return {p[0], p[1], p[2]};
  }
};

MeshReference::MeshReference() = default;
MeshReference::~MeshReference() = default;
MeshReference::MeshReference(MeshReference&&) noexcept = default;
MeshReference& MeshReference::operator=(MeshReference&&) noexcept = default;

const bake::Scene& MeshReference::scene() const { return impl_->scene; }
std::uint64_t MeshReference::triangles() const { return impl_ ? impl_->triangles : 0; }

runtime::Bounds MeshReference::bounds() const {
  runtime::Bounds b;
  if (!impl_) return b;
  b.min = glm::vec3(impl_->scene.bounds_min[0], impl_->scene.bounds_min[1], impl_->scene.bounds_min[2]);
  b.max = glm::vec3(impl_->scene.bounds_max[0], impl_->scene.bounds_max[1], impl_->scene.bounds_max[2]);
  return b;
}

Error MeshReference::build(bake::Scene scene, MeshReference* out) {
  *out = MeshReference();
  auto impl = std::make_unique<Impl>();
  impl->scene = std::move(scene);
  const bake::Scene& sc = impl->scene;
  for (std::size_t pi = 0; pi < sc.parts.size(); ++pi) {
    const bake::MeshPart& p = sc.parts[pi];
    const std::size_t nv = p.positions.size();
    const std::string name = p.name.empty() ? "part " + std::to_string(pi) : p.name;
    if ((!p.normals.empty() && p.normals.size() != nv) || (!p.colors.empty() && p.colors.size() != nv) ||
        (!p.uvs.empty() && p.uvs.size() != nv))
      return Error::make(ErrorCode::InvalidInput, name + ": attribute count differs from the position count");
    if (p.material >= static_cast<int>(sc.materials.size()) || p.material < -1)
      return Error::make(ErrorCode::InvalidInput, name + ": material index out of range");
    if (p.material >= 0) {
      const int tex = sc.materials[static_cast<std::size_t>(p.material)].texture;
      if (tex >= static_cast<int>(sc.textures.size()) || tex < -1)
        return Error::make(ErrorCode::InvalidInput, name + ": texture index out of range");
      if (tex >= 0) {
        const bake::Texture& t = sc.textures[static_cast<std::size_t>(tex)];
        if (t.width <= 0 || t.height <= 0 || t.rgba.size() != static_cast<std::size_t>(t.width) * t.height * 4)
          return Error::make(ErrorCode::InvalidInput, name + ": texture '" + t.name + "' has inconsistent size");
      }
    }
    for (const auto& v : p.positions)
      for (float c : v)
        if (!std::isfinite(c)) return Error::make(ErrorCode::InvalidInput, name + ": a vertex is not finite");
    for (const auto& t : p.triangles)
      if (t[0] >= nv || t[1] >= nv || t[2] >= nv)
        return Error::make(ErrorCode::InvalidInput, name + ": a triangle has an index out of range");
    impl->firstTriangle.push_back(impl->triangles);
    impl->triangles += p.triangles.size();
  }
  if (impl->triangles == 0) return Error::make(ErrorCode::InvalidInput, "scene has no triangles");
  if (impl->triangles >= std::numeric_limits<std::uint32_t>::max())
    return Error::make(ErrorCode::OverBudget, "scene has more than 2^32-2 triangles");

  impl->device = rtcNewDevice(nullptr);
  if (!impl->device) return Error::make(ErrorCode::Internal, "Embree: cannot create a device");
  impl->rtc = rtcNewScene(impl->device);
  rtcSetSceneFlags(impl->rtc, RTC_SCENE_FLAG_ROBUST);
  for (std::size_t pi = 0; pi < sc.parts.size(); ++pi) {
    const bake::MeshPart& p = sc.parts[pi];
    if (p.triangles.empty()) continue;
    RTCGeometry g = rtcNewGeometry(impl->device, RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                          3 * sizeof(float), p.positions.size()));
    auto* idx = static_cast<unsigned*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                               3 * sizeof(unsigned), p.triangles.size()));
    if (!v || !idx) {
      rtcReleaseGeometry(g);
      return Error::make(ErrorCode::Internal, "Embree: cannot allocate geometry buffers");
    }
    for (std::size_t i = 0; i < p.positions.size(); ++i)
      for (std::size_t a = 0; a < 3; ++a) {
        const float c = p.positions[i][a];
        v[3 * i + a] = c;
        const int ai = static_cast<int>(a);
        impl->boundsMin[ai] = std::min(impl->boundsMin[ai], c);
        impl->boundsMax[ai] = std::max(impl->boundsMax[ai], c);
      }
    for (std::size_t i = 0; i < p.triangles.size(); ++i)
      for (std::size_t a = 0; a < 3; ++a) idx[3 * i + a] = p.triangles[i][a];
    rtcCommitGeometry(g);
    rtcAttachGeometryByID(impl->rtc, g, static_cast<unsigned>(pi));  // geomID = part index
    rtcReleaseGeometry(g);
  }
  rtcCommitScene(impl->rtc);
  if (rtcGetDeviceError(impl->device) != RTC_ERROR_NONE)
    return Error::make(ErrorCode::Internal, "Embree: scene build failed");
  out->impl_ = std::move(impl);
  return Error::ok();
}

Error MeshReference::load(const std::string& path, MeshReference* out) {
  bake::Scene scene;
  if (Error e = bake::importScene(path, &scene)) return e;
  if (Error e = build(std::move(scene), out)) {
    e.message = path + ": " + e.message;
    return e;
  }
  return Error::ok();
}

runtime::Error MeshReference::render(const runtime::Camera& camera, const ReferenceOptions& options,
                                     runtime::Frame* frame) const {
  const auto start = std::chrono::steady_clock::now();
  if (!impl_) return runtime::Error::make(runtime::ErrorCode::InvalidArgument, "the mesh reference is empty");
  if (runtime::Error e = runtime::validateCamera(camera)) return e;
  if (runtime::Error e = runtime::validateShading(options.shading)) return e;
  const runtime::CameraBasis basis = runtime::cameraBasis(camera);
  const std::uint32_t W = camera.width, H = camera.height;
  const std::size_t n = static_cast<std::size_t>(W) * H;
  // Background everywhere first: the tiles write only the pixels they trace.
  runtime::prepareFrame(W, H, options.want_depth, options.want_ids, options.background, frame);
  const runtime::Shader shader(options.shading, basis);  // the SVO renderers' light for this camera
  const Impl& im = *impl_;
  // Pixels outside the projected rectangle of the vertices' bounds miss every triangle: the
  // same exact test the SVO backends use (runtime::projectedPixelRect), off on request.
  float rect[4] = {-1e30f, 1e30f, -1e30f, 1e30f};
  if (options.cull_outside_bounds) runtime::projectedPixelRect(basis, im.boundsMin, im.boundsMax, rect);

  // The pixels inside the rectangle, [kx0, kx1) x [ky0, ky1): the only ones traced.
  std::uint32_t kx0, kx1, ky0, ky1;
  runtime::insideRun(0, W, [&](std::uint32_t x) { const float f = static_cast<float>(x); return !(f < rect[0] || f > rect[1]); },
                     &kx0, &kx1);
  runtime::insideRun(0, H, [&](std::uint32_t y) { const float f = static_cast<float>(y); return !(f < rect[2] || f > rect[3]); },
                     &ky0, &ky1);

  std::atomic<std::uint64_t> coveredTotal{0};
  runtime::forEachTile(W, H, options.max_threads, [&](std::uint32_t x0, std::uint32_t y0, std::uint32_t x1, std::uint32_t y1) {
    std::uint64_t covered = 0;
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    // The tile's columns and rows inside the rectangle (the others are background).
    const std::uint32_t xa = std::clamp(kx0, x0, x1), xb = std::clamp(kx1, xa, x1);
    const std::uint32_t ya = std::clamp(ky0, y0, y1), yb = std::clamp(ky1, ya, y1);
    {
      for (std::uint32_t y = ya; y < yb; ++y) {
        for (std::uint32_t x = xa; x < xb; ++x) {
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
          rtcIntersect1(im.rtc, &ctx, &rh);
          if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;  // background, set by prepareFrame
          ++covered;
          const std::size_t part = rh.hit.geomID;
          const std::uint32_t tri = rh.hit.primID;
          const auto& t = im.scene.parts[part].triangles[tri];
          const Vec3d a = im.vertex(part, t[0]), b = im.vertex(part, t[1]), c = im.vertex(part, t[2]);
          const Vec3d bary{1.0 - static_cast<double>(rh.hit.u) - static_cast<double>(rh.hit.v),
                           static_cast<double>(rh.hit.u), static_cast<double>(rh.hit.v)};
          std::array<float, 3> lin, nrm;
          bake::geom::surfaceAttributes(im.scene, part, tri, bary, a, b, c, &lin, &nrm);
          glm::vec3 normal(nrm[0], nrm[1], nrm[2]);
          if (options.normals == NormalSource::Face) {
            const glm::vec3 ng(rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z);  // (v1-v0)x(v2-v0) in Embree
            const float l = glm::length(ng);
            if (l > 0.0f) normal = ng / l;
          }
          glm::vec3 base;
          for (int ch = 0; ch < 3; ++ch)
            base[ch] = static_cast<float>(bake::geom::linearToSrgb8(lin[static_cast<std::size_t>(ch)])) * (1.0f / 255.0f);
          shader.shade(base, normal, d, &frame->color[3 * p]);
          frame->coverage[p] = 1;
          if (options.want_depth) frame->depth[p] = rh.ray.tfar;
          if (options.want_ids) frame->ids[p] = static_cast<std::uint32_t>(im.firstTriangle[part] + tri + 1);
        }
      }
    }
    coveredTotal.fetch_add(covered, std::memory_order_relaxed);
  });
  runtime::FrameStats& st = frame->stats;
  st = runtime::FrameStats{};
  st.rays = n;
  st.pixels_covered = coveredTotal.load();
  st.render_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return {};
}

ClosestPoint MeshReference::closest(const std::array<double, 3>& p) const {
  ClosestPoint none;
  if (!impl_) return none;
  struct State {
    const Impl* impl;
    Vec3d p;
    ClosestPoint best;
    double bestD2;
    std::uint64_t bestKey;
  } st{impl_.get(), p, ClosestPoint{}, std::numeric_limits<double>::infinity(),
       std::numeric_limits<std::uint64_t>::max()};
  RTCPointQuery q;
  q.x = static_cast<float>(p[0]);
  q.y = static_cast<float>(p[1]);
  q.z = static_cast<float>(p[2]);
  q.time = 0.0f;
  q.radius = std::numeric_limits<float>::infinity();
  RTCPointQueryContext ctx;
  rtcInitPointQueryContext(&ctx);
  auto fn = [](RTCPointQueryFunctionArguments* args) -> bool {
    auto* s = static_cast<State*>(args->userPtr);
    const std::size_t part = args->geomID;
    const std::uint32_t tri = args->primID;
    const auto& t = s->impl->scene.parts[part].triangles[tri];
    Vec3d bary;
    const Vec3d c = bake::geom::closestPointOnTriangle(s->p, s->impl->vertex(part, t[0]), s->impl->vertex(part, t[1]),
                                                       s->impl->vertex(part, t[2]), &bary);
    const double dx = c[0] - s->p[0], dy = c[1] - s->p[1], dz = c[2] - s->p[2];
    const double d2 = dx * dx + dy * dy + dz * dz;
    const std::uint64_t key = s->impl->firstTriangle[part] + tri;
    if (d2 < s->bestD2 || (d2 == s->bestD2 && key < s->bestKey)) {
      s->bestD2 = d2;
      s->bestKey = key;
      s->best.found = true;
      s->best.part = static_cast<std::uint32_t>(part);
      s->best.triangle = tri;
      s->best.point = c;
      s->best.bary = bary;
      // Shrink the search radius, padded so that float rounding of the query point and of
      // Embree's box culling never drops a triangle at the same (double) distance.
      const double scale = std::max({std::fabs(s->p[0]), std::fabs(s->p[1]), std::fabs(s->p[2]), 1e-30});
      const float r = static_cast<float>(std::sqrt(d2) + 1e-6 * (std::sqrt(d2) + scale));
      if (r < args->query->radius) {
        args->query->radius = r;
        return true;
      }
    }
    return false;
  };
  rtcPointQuery(impl_->rtc, &q, &ctx, fn, &st);
  st.best.distance = st.best.found ? std::sqrt(st.bestD2) : 0.0;
  return st.best;
}

}  // namespace svo::reference
