// Scenes: transforms, the instance table, the BVH over instance boxes and the render-target
// checks (scene.h).
#include "svo/runtime/scene.h"

#include <glm/geometric.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

namespace svo::runtime {

// ---- Transform -----------------------------------------------------------------------------------

Transform Transform::translation(float x, float y, float z) {
  Transform t;
  t.m[12] = x;
  t.m[13] = y;
  t.m[14] = z;
  return t;
}

Transform Transform::scale(float x, float y, float z) {
  Transform t;
  t.m[0] = x;
  t.m[5] = y;
  t.m[10] = z;
  return t;
}

namespace {
constexpr double kPi = 3.14159265358979323846;
// sin/cos values within 1e-15 of 0 or +-1 are snapped, so that rotations by multiples of 90
// degrees are exact permutations (the identity tests of scene rendering rely on it).
double snap(double v) {
  if (std::fabs(v) < 1e-15) return 0.0;
  if (std::fabs(v - 1.0) < 1e-15) return 1.0;
  if (std::fabs(v + 1.0) < 1e-15) return -1.0;
  return v;
}
}  // namespace

Transform Transform::rotation(float degrees, float ax, float ay, float az) {
  const double len = std::sqrt(static_cast<double>(ax) * ax + static_cast<double>(ay) * ay +
                               static_cast<double>(az) * az);
  Transform t;
  if (!(len > 0.0) || !std::isfinite(len) || !std::isfinite(degrees)) {
    for (float& v : t.m) v = std::numeric_limits<float>::quiet_NaN();  // validate() reports it
    return t;
  }
  const double x = ax / len, y = ay / len, z = az / len;
  const double a = static_cast<double>(degrees) * kPi / 180.0;
  const double c = snap(std::cos(a)), s = snap(std::sin(a)), k = 1.0 - c;
  // Rodrigues; column-major m[col * 4 + row].
  const double r[3][3] = {{c + x * x * k, x * y * k - z * s, x * z * k + y * s},
                          {y * x * k + z * s, c + y * y * k, y * z * k - x * s},
                          {z * x * k - y * s, z * y * k + x * s, c + z * z * k}};
  for (int row = 0; row < 3; ++row)
    for (int col = 0; col < 3; ++col) t.m[col * 4 + row] = static_cast<float>(snap(r[row][col]));
  return t;
}

Transform Transform::operator*(const Transform& b) const {
  Transform r;
  for (int col = 0; col < 4; ++col)
    for (int row = 0; row < 4; ++row) {
      double v = 0.0;
      for (int k = 0; k < 4; ++k) v += static_cast<double>(m[k * 4 + row]) * b.m[col * 4 + k];
      r.m[col * 4 + row] = static_cast<float>(v);
    }
  return r;
}

glm::vec3 Transform::point(const glm::vec3& p) const {
  return {m[0] * p.x + m[4] * p.y + m[8] * p.z + m[12], m[1] * p.x + m[5] * p.y + m[9] * p.z + m[13],
          m[2] * p.x + m[6] * p.y + m[10] * p.z + m[14]};
}

glm::vec3 Transform::vector(const glm::vec3& v) const {
  return {m[0] * v.x + m[4] * v.y + m[8] * v.z, m[1] * v.x + m[5] * v.y + m[9] * v.z,
          m[2] * v.x + m[6] * v.y + m[10] * v.z};
}

namespace {
double det3(const float* m) {
  const double a = m[0], b = m[4], c = m[8], d = m[1], e = m[5], f = m[9], g = m[2], h = m[6], i = m[10];
  return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g);
}
// The inverse in double; false when singular or not finite.
bool inverseOf(const float* m, double out[16]) {
  const double det = det3(m);
  if (!(std::fabs(det) > 1e-30) || !std::isfinite(det)) return false;
  const double a = m[0], b = m[4], c = m[8], d = m[1], e = m[5], f = m[9], g = m[2], h = m[6], i = m[10];
  const double inv[3][3] = {{(e * i - f * h) / det, (c * h - b * i) / det, (b * f - c * e) / det},
                            {(f * g - d * i) / det, (a * i - c * g) / det, (c * d - a * f) / det},
                            {(d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det}};
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 3; ++col) out[col * 4 + row] = inv[row][col];
    out[12 + row] = -(inv[row][0] * m[12] + inv[row][1] * m[13] + inv[row][2] * m[14]);
    out[row * 4 + 3] = 0.0;
  }
  out[15] = 1.0;
  for (int k = 0; k < 16; ++k)
    if (!std::isfinite(out[k]) || std::fabs(out[k]) > 3.0e38) return false;
  return true;
}
}  // namespace

Error Transform::validate() const {
  for (float v : m)
    if (!std::isfinite(v)) return Error::make(ErrorCode::InvalidArgument, "transform has a non-finite entry");
  if (m[3] != 0.0f || m[7] != 0.0f || m[11] != 0.0f || m[15] != 1.0f)
    return Error::make(ErrorCode::InvalidArgument, "transform is not affine (its last row must be 0 0 0 1)");
  double inv[16];
  if (!inverseOf(m, inv))
    return Error::make(ErrorCode::InvalidArgument, "transform is singular (its linear part has no usable inverse)");
  return {};
}

Transform Transform::inverse() const {
  double inv[16];
  Transform t;
  if (!inverseOf(m, inv)) {
    for (float& v : t.m) v = std::numeric_limits<float>::quiet_NaN();
    return t;
  }
  for (int k = 0; k < 16; ++k) t.m[k] = static_cast<float>(inv[k]);
  return t;
}

bool Transform::isIdentity() const {
  const Transform id;
  for (int k = 0; k < 16; ++k)
    if (m[k] != id.m[k]) return false;
  return true;
}

CameraBasis objectBasis(const CameraBasis& world, const Transform& toObject) {
  CameraBasis b = world;
  b.eye = toObject.point(world.eye);
  b.forward = toObject.vector(world.forward);
  b.right = toObject.vector(world.right);
  b.up = toObject.vector(world.up);
  return b;
}

Bounds transformBounds(const Transform& t, const Bounds& b) {
  Bounds r;
  r.min = glm::vec3(std::numeric_limits<float>::infinity());
  r.max = glm::vec3(-std::numeric_limits<float>::infinity());
  for (unsigned k = 0; k < 8; ++k) {
    const glm::vec3 c((k & 1u) ? b.max.x : b.min.x, (k & 2u) ? b.max.y : b.min.y, (k & 4u) ? b.max.z : b.min.z);
    const glm::vec3 p = t.point(c);
    r.min = glm::min(r.min, p);
    r.max = glm::max(r.max, p);
  }
  return r;
}

// ---- Scene ---------------------------------------------------------------------------------

namespace {
// Process-wide, so that no two scenes ever share a revision: a cache keyed on revision() alone
// (the GL scene renderer's BVH) cannot take a new scene built at a destroyed one's address
// after as many changes for the old one.
std::uint64_t nextRevision() {
  static std::atomic<std::uint64_t> counter{0};
  return counter.fetch_add(1, std::memory_order_relaxed) + 1;
}
}  // namespace

struct Scene::Impl {
  std::vector<std::shared_ptr<const SvoObject>> objects;
  std::vector<InstanceRecord> instances;
  std::vector<InstanceHandle> free;  // removed slots, reused last-freed first
  std::size_t alive = 0;
  std::uint64_t revision = nextRevision();
};

Scene::Scene() : impl_(std::make_unique<Impl>()) {}
Scene::~Scene() = default;
Scene::Scene(Scene&&) noexcept = default;
Scene& Scene::operator=(Scene&&) noexcept = default;

Error Scene::addObject(std::shared_ptr<const SvoObject> object, ObjectHandle* out) {
  if (!object || object->empty()) return Error::make(ErrorCode::InvalidArgument, "scene object is empty (not opened)");
  if (impl_->objects.size() >= kInvalidHandle)
    return Error::make(ErrorCode::OutOfMemory, "scene holds the most objects a handle can name");
  impl_->objects.push_back(std::move(object));
  if (out) *out = static_cast<ObjectHandle>(impl_->objects.size() - 1);
  impl_->revision = nextRevision();
  return {};
}

std::size_t Scene::objectCount() const { return impl_->objects.size(); }
const SvoObject& Scene::object(ObjectHandle h) const { return *impl_->objects[h]; }
std::shared_ptr<const SvoObject> Scene::objectPtr(ObjectHandle h) const {
  return h < impl_->objects.size() ? impl_->objects[h] : nullptr;
}

namespace {
bool liveHandle(const std::vector<InstanceRecord>& v, InstanceHandle h) { return h < v.size() && v[h].alive; }
std::string handleText(InstanceHandle h) { return "instance handle " + std::to_string(h); }
}  // namespace

Error Scene::addInstance(ObjectHandle object, const Transform& toWorld, std::uint32_t userId, InstanceHandle* out) {
  if (object >= impl_->objects.size())
    return Error::make(ErrorCode::InvalidArgument, "object handle " + std::to_string(object) + " is not in the scene");
  if (std::string e = toWorld.validate().message; !e.empty())
    return Error::make(ErrorCode::InvalidArgument, "instance " + e);
  InstanceRecord r;
  r.object = object;
  r.to_world = toWorld;
  r.to_object = toWorld.inverse();
  r.user_id = userId;
  r.visible = true;
  r.alive = true;
  InstanceHandle h;
  if (!impl_->free.empty()) {
    h = impl_->free.back();
    impl_->free.pop_back();
    impl_->instances[h] = r;
  } else {
    if (impl_->instances.size() >= kInvalidHandle)
      return Error::make(ErrorCode::OutOfMemory, "scene holds the most instances a handle can name");
    h = static_cast<InstanceHandle>(impl_->instances.size());
    impl_->instances.push_back(r);
  }
  ++impl_->alive;
  impl_->revision = nextRevision();
  if (out) *out = h;
  return {};
}

Error Scene::removeInstance(InstanceHandle h) {
  if (!liveHandle(impl_->instances, h)) return Error::make(ErrorCode::InvalidArgument, handleText(h) + " is not alive");
  impl_->instances[h] = InstanceRecord{};
  impl_->free.push_back(h);
  --impl_->alive;
  impl_->revision = nextRevision();
  return {};
}

Error Scene::setTransform(InstanceHandle h, const Transform& toWorld) {
  if (!liveHandle(impl_->instances, h)) return Error::make(ErrorCode::InvalidArgument, handleText(h) + " is not alive");
  if (std::string e = toWorld.validate().message; !e.empty())
    return Error::make(ErrorCode::InvalidArgument, "instance " + e);
  impl_->instances[h].to_world = toWorld;
  impl_->instances[h].to_object = toWorld.inverse();
  impl_->revision = nextRevision();
  return {};
}

Error Scene::setVisible(InstanceHandle h, bool visible) {
  if (!liveHandle(impl_->instances, h)) return Error::make(ErrorCode::InvalidArgument, handleText(h) + " is not alive");
  impl_->instances[h].visible = visible;
  impl_->revision = nextRevision();
  return {};
}

std::size_t Scene::instanceSlots() const { return impl_->instances.size(); }
std::size_t Scene::instanceCount() const { return impl_->alive; }
const InstanceRecord& Scene::instance(InstanceHandle h) const { return impl_->instances[h]; }

Bounds Scene::worldBounds() const {
  Bounds r;
  bool any = false;
  for (const InstanceRecord& in : impl_->instances) {
    if (!in.alive || !in.visible) continue;
    const Bounds b = transformBounds(in.to_world, impl_->objects[in.object]->bounds());
    if (!any) {
      r = b;
      any = true;
    } else {
      r.min = glm::min(r.min, b.min);
      r.max = glm::max(r.max, b.max);
    }
  }
  return r;
}

std::uint64_t Scene::revision() const { return impl_->revision; }

// ---- BVH -------------------------------------------------------------------------------------

namespace {
constexpr std::uint32_t kLeafItems = 4;

void setBox(BvhNode* n, const Bounds& b) {
  for (int a = 0; a < 3; ++a) {
    n->min[a] = b.min[a];
    n->max[a] = b.max[a];
  }
}
void growBox(BvhNode* n, const BvhNode& c) {
  for (int a = 0; a < 3; ++a) {
    n->min[a] = std::min(n->min[a], c.min[a]);
    n->max[a] = std::max(n->max[a], c.max[a]);
  }
}
void boxOfItems(const std::vector<Bounds>& boxes, const std::uint32_t* first, std::uint32_t count, BvhNode* n) {
  setBox(n, boxes[first[0]]);
  for (std::uint32_t k = 1; k < count; ++k) {
    const Bounds& b = boxes[first[k]];
    for (int a = 0; a < 3; ++a) {
      n->min[a] = std::min(n->min[a], b.min[a]);
      n->max[a] = std::max(n->max[a], b.max[a]);
    }
  }
}
}  // namespace

void Bvh::build(const std::vector<Bounds>& boxes) {
  nodes.clear();
  items.resize(boxes.size());
  std::iota(items.begin(), items.end(), 0u);
  if (boxes.empty()) return;
  nodes.reserve(2 * (boxes.size() / kLeafItems + 1));
  nodes.emplace_back();
  // Explicit stack of (node, first item, count).
  struct Task {
    std::uint32_t node, first, count;
  };
  std::vector<Task> tasks{{0u, 0u, static_cast<std::uint32_t>(boxes.size())}};
  while (!tasks.empty()) {
    const Task t = tasks.back();
    tasks.pop_back();
    std::uint32_t* it = items.data() + t.first;
    if (t.count <= kLeafItems) {
      BvhNode& n = nodes[t.node];
      boxOfItems(boxes, it, t.count, &n);
      n.first = t.first;
      n.count = t.count;
      continue;
    }
    // Longest axis of the centroids' box; split at the median (ties by index: a total order,
    // so the same boxes give the same tree on every run).
    float lo[3] = {1e38f, 1e38f, 1e38f}, hi[3] = {-1e38f, -1e38f, -1e38f};
    for (std::uint32_t k = 0; k < t.count; ++k) {
      const glm::vec3 c = boxes[it[k]].center();
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], c[a]);
        hi[a] = std::max(hi[a], c[a]);
      }
    }
    int axis = 0;
    for (int a = 1; a < 3; ++a)
      if (hi[a] - lo[a] > hi[axis] - lo[axis]) axis = a;
    const std::uint32_t half = t.count / 2;
    std::nth_element(it, it + half, it + t.count, [&](std::uint32_t a, std::uint32_t b) {
      const float ca = boxes[a].min[axis] + boxes[a].max[axis], cb = boxes[b].min[axis] + boxes[b].max[axis];
      return ca < cb || (ca == cb && a < b);
    });
    const std::uint32_t left = static_cast<std::uint32_t>(nodes.size());
    nodes.emplace_back();
    nodes.emplace_back();
    nodes[t.node].first = left;
    nodes[t.node].count = 0;
    tasks.push_back({left + 1, t.first + half, t.count - half});
    tasks.push_back({left, t.first, half});
  }
  refit(boxes);
}

void Bvh::refit(const std::vector<Bounds>& boxes) {
  // Children always follow their parent in `nodes`, so a reverse sweep sees them first.
  for (std::size_t i = nodes.size(); i-- > 0;) {
    BvhNode& n = nodes[i];
    if (n.count > 0) {
      boxOfItems(boxes, items.data() + n.first, n.count, &n);
    } else {
      n.min[0] = n.min[1] = n.min[2] = 1e38f;
      n.max[0] = n.max[1] = n.max[2] = -1e38f;
      growBox(&n, nodes[n.first]);
      growBox(&n, nodes[n.first + 1]);
    }
  }
}

Error validateSceneNodeLods(const Scene& scene, const CameraBasis& view, const SceneRenderOptions& options) {
  if (options.base.node_lod.enabled)
    return Error::make(ErrorCode::InvalidArgument,
                       "scenes take node-granular LOD per instance (SceneRenderOptions::node_lods), not in base");
  if (!options.node_lods.empty() && options.node_lods.size() != scene.instanceSlots())
    return Error::make(ErrorCode::InvalidArgument, "per-instance node LODs: " + std::to_string(options.node_lods.size()) +
                                                       " given for " + std::to_string(scene.instanceSlots()) +
                                                       " instance slots");
  for (const NodeLod& n : options.node_lods) {
    if (!n.enabled) continue;
    if (view.orthographic() && n.form != NodeLodForm::Constant)
      return Error::make(ErrorCode::Unsupported, "node-granular LOD by distance needs a perspective view");
    if (!std::isfinite(n.a) || !std::isfinite(n.b) || (n.form == NodeLodForm::Linear && !(n.b > 0.0)))
      return Error::make(ErrorCode::InvalidArgument, "a per-instance node LOD has non-finite or non-positive parameters");
  }
  return {};
}

// ---- Targets -----------------------------------------------------------------------------------

Error validateBasis(const CameraBasis& b) {
  if (b.width < 1 || b.width > kMaxImageSide || b.height < 1 || b.height > kMaxImageSide ||
      static_cast<std::uint64_t>(b.width) * b.height > kMaxImagePixels)
    return Error::make(ErrorCode::InvalidArgument, "camera image " + std::to_string(b.width) + "x" +
                                                       std::to_string(b.height) + " is outside 1.." +
                                                       std::to_string(kMaxImageSide) + " per side and " +
                                                       std::to_string(kMaxImagePixels) + " pixels");
  const float v[] = {b.eye.x, b.eye.y, b.eye.z, b.forward.x, b.forward.y, b.forward.z, b.right.x, b.right.y,
                     b.right.z, b.up.x, b.up.y, b.up.z, b.tan_half_fov_y, b.aspect, b.shift_x, b.shift_y,
                     b.jitter_x, b.jitter_y, b.near_depth, b.proj_zz, b.proj_zw};
  for (float x : v)
    if (!std::isfinite(x)) return Error::make(ErrorCode::InvalidArgument, "camera basis has a non-finite field");
  if (!(b.tan_half_fov_y > 0.0f) || !(b.aspect > 0.0f))
    return Error::make(ErrorCode::InvalidArgument, "camera basis needs a positive field of view and aspect");
  if (!(glm::dot(b.forward, b.forward) > 0.0f))
    return Error::make(ErrorCode::InvalidArgument, "camera basis has a zero forward vector");
  if (!(b.near_depth >= 0.0f) || std::isnan(b.far_depth) || !(b.far_depth > b.near_depth))
    return Error::make(ErrorCode::InvalidArgument, "camera basis needs 0 <= near < far");
  return {};
}

bool depthTestPasses(DepthFunc f, float incoming, float stored) {
  switch (f) {
    case DepthFunc::Less: return incoming < stored;
    case DepthFunc::LessEqual: return incoming <= stored;
    case DepthFunc::Greater: return incoming > stored;
    case DepthFunc::GreaterEqual: return incoming >= stored;
    case DepthFunc::Always: return true;
  }
  return false;
}


namespace {
Rect viewportOf(const RenderTargets& t) {
  return (t.viewport.w == 0 && t.viewport.h == 0) ? Rect{0, 0, t.width, t.height} : t.viewport;
}
}  // namespace

TargetRegion targetRegion(const RenderTargets& t, std::uint32_t width, std::uint32_t height) {
  TargetRegion r;
  r.viewport = viewportOf(t);
  const std::int64_t vx = r.viewport.x, vy = r.viewport.y;
  r.x0 = std::max<std::int64_t>(0, -vx);
  r.y0 = std::max<std::int64_t>(0, -vy);
  r.x1 = std::min<std::int64_t>(width, static_cast<std::int64_t>(t.width) - vx);
  r.y1 = std::min<std::int64_t>(height, static_cast<std::int64_t>(t.height) - vy);
  if (t.scissor.w != 0 || t.scissor.h != 0) {
    r.x0 = std::max<std::int64_t>(r.x0, static_cast<std::int64_t>(t.scissor.x) - vx);
    r.y0 = std::max<std::int64_t>(r.y0, static_cast<std::int64_t>(t.scissor.y) - vy);
    r.x1 = std::min<std::int64_t>(r.x1, static_cast<std::int64_t>(t.scissor.x) + t.scissor.w - vx);
    r.y1 = std::min<std::int64_t>(r.y1, static_cast<std::int64_t>(t.scissor.y) + t.scissor.h - vy);
  }
  return r;
}

float clearDepthValue(const RenderTargets& t, const CameraBasis& basis) {
  if (t.depth_mode != DepthMode::Window) return std::numeric_limits<float>::infinity();
  return reversedDepth(basis) ? 0.0f : 1.0f;
}

Error validateTargets(const RenderTargets& t, const CameraBasis& basis) {
  if (t.width < 1 || t.height < 1 || t.width > kMaxImageSide || t.height > kMaxImageSide)
    return Error::make(ErrorCode::InvalidArgument, "render target size " + std::to_string(t.width) + "x" +
                                                       std::to_string(t.height) + " is outside 1.." +
                                                       std::to_string(kMaxImageSide) + " per side");
  const std::size_t channels = t.color_format == ColorFormat::RGBA8 ? 4 : 3;
  if (t.color && t.color_stride < channels * t.width)
    return Error::make(ErrorCode::InvalidArgument, "colour stride " + std::to_string(t.color_stride) +
                                                       " is less than " + std::to_string(channels * t.width) +
                                                       " bytes per row");
  if (t.depth && t.depth_stride < t.width)
    return Error::make(ErrorCode::InvalidArgument, "depth stride is less than the target width");
  if (t.instance_ids && t.instance_id_stride < t.width)
    return Error::make(ErrorCode::InvalidArgument, "instance id stride is less than the target width");
  if (t.node_ids && t.node_id_stride < t.width)
    return Error::make(ErrorCode::InvalidArgument, "node id stride is less than the target width");
  if (t.coverage && t.coverage_stride < t.width)
    return Error::make(ErrorCode::InvalidArgument, "coverage stride is less than the target width");
  if (t.instance_handles && t.instance_handle_stride < t.width)
    return Error::make(ErrorCode::InvalidArgument, "instance handle stride is less than the target width");
  const Rect vp = viewportOf(t);
  if (vp.w != basis.width || vp.h != basis.height)
    return Error::make(ErrorCode::InvalidArgument, "viewport " + std::to_string(vp.w) + "x" + std::to_string(vp.h) +
                                                       " differs from the camera image " + std::to_string(basis.width) +
                                                       "x" + std::to_string(basis.height));
  if (std::abs(static_cast<long long>(vp.x)) > (1ll << 30) || std::abs(static_cast<long long>(vp.y)) > (1ll << 30))
    return Error::make(ErrorCode::InvalidArgument, "viewport origin is out of range");
  if (t.depth_mode == DepthMode::Window && t.depth) {
    if (basis.proj_zz == 0.0f && basis.proj_zw == 0.0f)
      return Error::make(
          ErrorCode::InvalidArgument,
          "window depth needs a projection with a depth range (a near plane > 0 for perspective, a finite far "
          "plane for orthographic)");
  }
  return {};
}

}  // namespace svo::runtime
