// Shared internals of the OpenGL backend (gl_common.h): program compilation, buffers, the
// per-object upload and its cache, and the per-object uniforms.
#include "gl_common.h"

#include "cpu_trace.h"
#include "shaders.h"

#include "svo/format/slab.h"
#include "svo/runtime/camera.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>

namespace svo::runtime::gl::detail {

void set3(float* dst, const glm::vec3& v, float w) {
  dst[0] = v.x;
  dst[1] = v.y;
  dst[2] = v.z;
  dst[3] = w;
}

std::uint64_t align16(std::uint64_t v) { return (v + 15u) & ~std::uint64_t{15}; }

void setClassicCamera(FrameUniforms* u, const glm::vec3& forward) {
  set3(u->depth_row, forward, 1.0f);
  std::fill(std::begin(u->proj), std::end(u->proj), 0.0f);
  u->range[0] = 0.0f;
  u->range[1] = std::numeric_limits<float>::infinity();
  u->range[2] = u->range[3] = 0.0f;
  std::fill(std::begin(u->win), std::end(u->win), 0.0f);
  std::fill(std::begin(u->flags), std::end(u->flags), 0u);
  std::fill(std::begin(u->normal_mat), std::end(u->normal_mat), 0.0f);
}

std::vector<float> srgbLuts() {
  constexpr int n = 4096;
  std::vector<float> t(2 * (n + 1));
  for (int i = 0; i <= n; ++i) {
    const float x = static_cast<float>(i) / static_cast<float>(n);
    t[static_cast<std::size_t>(i)] = x <= 0.04045f ? x / 12.92f : std::pow((x + 0.055f) / 1.055f, 2.4f);
    t[static_cast<std::size_t>(n + 1 + i)] = x <= 0.0031308f ? x * 12.92f : 1.055f * std::pow(x, 1.0f / 2.4f) - 0.055f;
  }
  return t;
}

std::string compileProgram(const std::vector<std::pair<GLenum, std::vector<const char*>>>& stages,
                           const char* name, GLuint* out) {
  *out = 0;
  GLuint prog = glCreateProgram();
  std::vector<GLuint> shaders;
  std::string err;
  for (const auto& st : stages) {
    GLuint sh = glCreateShader(st.first);
    glShaderSource(sh, static_cast<GLsizei>(st.second.size()), st.second.data(), nullptr);
    glCompileShader(sh);
    GLint ok = 0;
    glGetShaderiv(sh, GL_COMPILE_STATUS, &ok);
    if (!ok) {
      GLint len = 0;
      glGetShaderiv(sh, GL_INFO_LOG_LENGTH, &len);
      std::string log(static_cast<std::size_t>(std::max(len, 1)), '\0');
      glGetShaderInfoLog(sh, len, nullptr, log.data());
      err = std::string("shader compile error in program '") + name + "': " + log.c_str();
      glDeleteShader(sh);
      break;
    }
    glAttachShader(prog, sh);
    shaders.push_back(sh);
  }
  if (err.empty()) {
    glLinkProgram(prog);
    GLint ok = 0;
    glGetProgramiv(prog, GL_LINK_STATUS, &ok);
    if (!ok) {
      GLint len = 0;
      glGetProgramiv(prog, GL_INFO_LOG_LENGTH, &len);
      std::string log(static_cast<std::size_t>(std::max(len, 1)), '\0');
      glGetProgramInfoLog(prog, len, nullptr, log.data());
      err = std::string("program link error in '") + name + "': " + log.c_str();
    }
  }
  for (GLuint sh : shaders) {
    glDetachShader(prog, sh);
    glDeleteShader(sh);
  }
  if (!err.empty()) {
    glDeleteProgram(prog);
    return err;
  }
  *out = prog;
  return {};
}

std::uint64_t bufferBytes(std::uint64_t bytes) { return std::max<std::uint64_t>(bytes, 16); }

GLuint makeBuffer(std::uint64_t bytes, const void* data, GLbitfield flags) {
  GLuint b = 0;
  glCreateBuffers(1, &b);
  glNamedBufferStorage(b, static_cast<GLsizeiptr>(bufferBytes(bytes)), nullptr, flags | GL_DYNAMIC_STORAGE_BIT);
  if (data != nullptr && bytes > 0) glNamedBufferSubData(b, 0, static_cast<GLsizeiptr>(bytes), data);
  return b;
}

void GpuObject::destroy() {
  GLuint bufs[] = {masks, ranks, colors, normals, fade, level_table, dirs, coords, slabs};
  for (GLuint b : bufs)
    if (b != 0) glDeleteBuffers(1, &b);
  masks = ranks = colors = normals = fade = level_table = dirs = coords = slabs = 0;
}

void GpuObject::bind(GLuint fallback) const {
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindMasks, masks);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindRanks, ranks);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindColors, colors);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindNormals, normals);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindFade, fade);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindLevels, level_table);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindDirs, dirs);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindCoords, coords != 0 ? coords : fallback);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindSlabs, slabs != 0 ? slabs : fallback);
}

bool drawsSlabs(const SvoObject& object, const RenderOptions& options) {
  return options.voxel_shape == VoxelShape::Auto && object.hasSlabs();
}

ObjectCache::Key ObjectCache::keyOf(const SvoObject& object) {
  // A streamed object (streaming.h) has no whole-file buffer and its resident prefix of levels
  // changes: it is recognised by its address and resident level count.
  if (object.streamed())
    return std::make_tuple(reinterpret_cast<const std::uint8_t*>(&object), static_cast<std::size_t>(object.levelCount()),
                           object.header().header_checksum);
  return std::make_tuple(object.view().data(), object.view().size(), object.header().header_checksum);
}

std::string ObjectCache::get(const SvoObject& object, bool coordinates, GpuObject** out, bool slabs) {
  *out = nullptr;
  GpuObject* o = nullptr;
  if (std::string e = upload(object, &o); !e.empty()) return e;
  if (coordinates)
    if (std::string e = buildCoordinates(object, o); !e.empty()) return e;
  if (slabs)
    if (std::string e = buildSlabs(object, o); !e.empty()) return e;
  *out = o;
  return {};
}

const GpuObject* ObjectCache::find(const SvoObject& object) const {
  if (object.empty()) return nullptr;
  auto it = objects_.find(keyOf(object));
  return it == objects_.end() ? nullptr : &it->second;
}

void ObjectCache::evict(const SvoObject& object) {
  if (object.empty()) return;
  auto it = objects_.find(keyOf(object));
  if (it == objects_.end()) return;
  it->second.destroy();
  objects_.erase(it);
}

void ObjectCache::destroyAll() {
  for (auto& kv : objects_) kv.second.destroy();
  objects_.clear();
}

std::uint64_t ObjectCache::totalBytes() const {
  std::uint64_t b = 0;
  for (const auto& kv : objects_) b += kv.second.mem.total();
  return b;
}

GpuMemory ObjectCache::memory(const SvoObject& object) const {
  const GpuObject* o = find(object);
  return o != nullptr ? o->mem : GpuMemory{};
}

std::string ObjectCache::upload(const SvoObject& object, GpuObject** out) {
  const format::View& view = object.view();
  const Key key = keyOf(object);
  auto it = objects_.find(key);
  if (it != objects_.end()) {
    *out = &it->second;
    return {};
  }
  if (object.streamed()) {
    // The resident levels changed since the last upload: the prefix is uploaded again (each
    // level is about 4x the one above, so re-uploading on every arrival costs about 1.3x the
    // final upload in all) and the upload of the old prefix goes.
    for (auto s = objects_.begin(); s != objects_.end();) {
      if (std::get<0>(s->first) == std::get<0>(key) && std::get<2>(s->first) == std::get<2>(key)) {
        s->second.destroy();
        s = objects_.erase(s);
      } else {
        ++s;
      }
    }
  }
  const std::string name = object.name().empty() ? std::string("object") : object.name();
  if (view.directionsPerSlot() < format::kDirectionsPerSlot)
    return name + ": direction table has " + std::to_string(view.directionsPerSlot()) + " entries per slot, " +
           std::to_string(format::kDirectionsPerSlot) + " needed";
  GpuObject o;
  o.data = view.data();
  o.size = view.size();
  o.checksum = object.header().header_checksum;
  o.levels = object.levelCount();
  const std::uint32_t finest = object.finestLevel();
  // Concatenate each kind of section over the levels, each level's part 16-byte aligned.
  std::vector<std::uint8_t> masks, ranks, colors, normals, fade;
  auto append = [](std::vector<std::uint8_t>* dst, const std::uint8_t* src, std::uint64_t n) {
    const std::uint64_t off = dst->size();
    if (n > 0) dst->insert(dst->end(), src, src + n);
    dst->resize(align16(dst->size()), 0);
    return off;
  };
  // The shaders address each kind of section by 32-bit byte offsets into one buffer: refuse an
  // object whose concatenation would pass them (or the GPU's storage-block limit) before copying.
  {
    std::uint64_t bytes[5] = {16, 16, 16, 16, 16};  // masks, ranks, colours, normals, fade (+ the 16 guard bytes)
    std::uint64_t above = 0;
    for (std::uint32_t l = 0; l < o.levels; ++l) {
      const format::LevelView& lv = object.level(l);
      const std::uint64_t n = lv.node_count;
      const std::string limit = format::nodeLimitError(l, n, above);
      if (!limit.empty()) return name + ": " + limit;
      above += n;
      if (l < finest) {
        bytes[0] += align16(n);
        bytes[1] += align16(4 * ((n + 7) / 8));
        bytes[4] += align16((lv.redundant_count + 1) / 2);
      }
      bytes[2] += align16(3 * n);
      bytes[3] += align16(2 * n);
    }
    const char* what[5] = {"masks", "ranks", "colours", "normals", "fade indices"};
    for (int k = 0; k < 5; ++k) {
      if (bytes[k] >= (1ull << 32))
        return name + ": its " + what[k] + " take " + std::to_string(bytes[k]) +
               " bytes, more than the GL backend's 32-bit buffer offsets address (4294967295)";
      if (bytes[k] > static_cast<std::uint64_t>(max_ssbo))
        return name + ": its " + what[k] + " take " + std::to_string(bytes[k]) +
               " bytes, more than this GPU's storage-block limit of " + std::to_string(max_ssbo) + " bytes";
    }
  }
  const format::NodeIds& ids = object.view().nodeIds();
  for (std::uint32_t l = 0; l < o.levels; ++l) {
    const format::LevelView& lv = object.level(l);
    const std::uint64_t n = lv.node_count;
    LevelInfoGpu li{};
    li.node_count = static_cast<std::uint32_t>(n);
    li.id_base = ids.base(l);
    li.redundant_count = static_cast<std::uint32_t>(l < finest ? lv.redundant_count : 0);
    if (l < finest) {
      li.mask_off = static_cast<std::uint32_t>(append(&masks, lv.masks, n));
      li.rank_off = static_cast<std::uint32_t>(append(&ranks, lv.ranks, 4 * ((n + 7) / 8)) / 4);
      li.fade_off = lv.fade == nullptr ? kFadeOffFromMasks
                                       : static_cast<std::uint32_t>(append(&fade, lv.fade, (lv.redundant_count + 1) / 2));
    }
    li.color_off = static_cast<std::uint32_t>(append(&colors, lv.colors, 3 * n));
    li.normal_off = static_cast<std::uint32_t>(append(&normals, lv.normals, 2 * n));
    o.info.push_back(li);
    o.nodes.push_back(n);
  }
  // 16 zero bytes after the last level: an index clamped into an empty level stays in bounds.
  for (std::vector<std::uint8_t>* v : {&masks, &ranks, &colors, &normals, &fade}) v->resize(v->size() + 16, 0);
  std::array<float, 4 * format::kDirectionSlots * format::kDirectionsPerSlot> dirs{};
  for (unsigned s = 0; s < format::kDirectionSlots; ++s)
    for (unsigned k = 0; k < format::kDirectionsPerSlot; ++k)
      std::memcpy(&dirs[4 * (s * format::kDirectionsPerSlot + k)], object.direction(s, k), 4 * sizeof(float));
  o.masks = makeBuffer(masks.size(), masks.data());
  o.ranks = makeBuffer(ranks.size(), ranks.data());
  o.colors = makeBuffer(colors.size(), colors.data());
  o.normals = makeBuffer(normals.size(), normals.data());
  o.fade = makeBuffer(fade.size(), fade.data());
  o.level_table = makeBuffer(o.info.size() * sizeof(LevelInfoGpu), o.info.data());
  o.dirs = makeBuffer(sizeof dirs, dirs.data());
  o.mem.structure = align16(masks.size()) + align16(ranks.size()) + align16(o.info.size() * sizeof(LevelInfoGpu));
  o.mem.attributes = align16(colors.size()) + align16(normals.size());
  o.mem.directions = align16(fade.size()) + sizeof dirs;
  auto ins = objects_.emplace(key, std::move(o));
  *out = &ins.first->second;
  return {};
}

// Integer coordinates of every node, found by walking the masks down from the root with a
// running child counter (children are stored parent by parent), bounds-checked against each
// level's node count. Packed 10+10+10 bits for levels <= 10, else 16+16 | 16 in two words.
std::string ObjectCache::buildCoordinates(const SvoObject& object, GpuObject* o) {
  if (o->coords != 0) return {};
  const std::string name = object.name().empty() ? std::string("object") : object.name();
  std::vector<std::uint32_t> packed;
  std::vector<std::array<std::uint32_t, 3>> cur{{0, 0, 0}}, next;
  for (std::uint32_t l = 0; l < o->levels; ++l) {
    if (cur.size() != o->nodes[l])
      return name + ": level " + std::to_string(l) + " holds " + std::to_string(o->nodes[l]) +
             " nodes but the masks above it give " + std::to_string(cur.size());
    o->info[l].coord_off = static_cast<std::uint32_t>(packed.size());
    for (const auto& c : cur) {
      if (l <= 10) {
        packed.push_back(c[0] | (c[1] << 10) | (c[2] << 20));
      } else {
        packed.push_back(c[0] | (c[1] << 16));
        packed.push_back(c[2]);
      }
    }
    while (packed.size() % 4 != 0) packed.push_back(0);
    if (l + 1 == o->levels) break;
    const format::LevelView& lv = object.level(l);
    next.clear();
    const std::uint64_t limit = o->nodes[l + 1];
    for (std::size_t i = 0; i < cur.size(); ++i) {
      const unsigned m = lv.mask(i);
      for (unsigned s = 0; s < 8; ++s) {
        if (!((m >> s) & 1u)) continue;
        if (next.size() >= limit)
          return name + ": the masks of level " + std::to_string(l) + " claim more children than level " +
                 std::to_string(l + 1) + "'s " + std::to_string(limit) + " nodes";
        next.push_back({2 * cur[i][0] + (s & 1u), 2 * cur[i][1] + ((s >> 1) & 1u), 2 * cur[i][2] + ((s >> 2) & 1u)});
      }
    }
    cur.swap(next);
  }
  const std::uint64_t bytes = packed.size() * 4;
  if (bytes > static_cast<std::uint64_t>(max_ssbo))
    return name + ": node coordinates take " + std::to_string(bytes) + " bytes, more than the storage-block limit";
  o->coords = makeBuffer(bytes, packed.data());
  o->mem.coordinates = align16(bytes);
  glNamedBufferSubData(o->level_table, 0, static_cast<GLsizeiptr>(o->info.size() * sizeof(LevelInfoGpu)), o->info.data());
  return {};
}

// The slab buffer (shaders.h kSlab): the decode tables and per-level cell edges and offsets in
// a 320-byte head, then the file's slab bytes byte for byte, each level 16-byte aligned, and 16
// guard bytes. Built on the first draw with slabs only, so a file drawn as cubes costs nothing.
std::string ObjectCache::buildSlabs(const SvoObject& object, GpuObject* o) {
  if (o->slabs != 0) return {};
  const std::string name = object.name().empty() ? std::string("object") : object.name();
  if (!object.hasSlabs()) return name + ": the file has no voxel shapes (slabs) to draw";
  constexpr std::uint64_t kHeadWords = 80;  // 74 used, 16-byte aligned
  static_assert(57 + format::kMaxLevels <= kHeadWords, "slab head layout (shaders.h kSlab)");
  std::vector<std::uint32_t> head(kHeadWords, 0);
  auto bits = [](float f) {
    std::uint32_t b = 0;
    std::memcpy(&b, &f, 4);
    return b;
  };
  for (unsigned oq = 0; oq < 32; ++oq) head[oq] = bits(format::decodeSlab(static_cast<std::uint8_t>(oq << 3)).offset);
  for (unsigned hq = 0; hq < 8; ++hq) head[32 + hq] = bits(format::decodeSlab(static_cast<std::uint8_t>(hq)).half);
  std::vector<std::uint8_t> bytes(kHeadWords * 4, 0);
  for (std::uint32_t l = 0; l < o->levels && l < format::kMaxLevels; ++l) {
    head[40 + l] = bits(object.cellSize(l));
    head[57 + l] = static_cast<std::uint32_t>(bytes.size());
    const std::uint8_t* src = object.slabs(l);
    bytes.insert(bytes.end(), src, src + o->nodes[l]);
    bytes.resize(align16(bytes.size()), 0);
  }
  bytes.resize(bytes.size() + 16, 0);
  std::memcpy(bytes.data(), head.data(), head.size() * 4);
  if (bytes.size() > static_cast<std::uint64_t>(max_ssbo) || bytes.size() >= (1ull << 32))
    return name + ": its slabs take " + std::to_string(bytes.size()) +
           " bytes, more than this GPU's storage-block limit of " + std::to_string(max_ssbo) + " bytes";
  o->slabs = makeBuffer(bytes.size(), bytes.data());
  o->mem.shape = align16(bytes.size());
  return {};
}

void fillObjectUniforms(FrameUniforms* u, const SvoObject& object, const LodSplit& lod, const RenderOptions& options,
                        const CameraBasis& basis, const glm::vec3& light, const Bounds* clipBoxIn) {
  const Bounds grid = object.gridBounds();
  set3(u->eye, basis.eye);
  set3(u->forward, basis.forward);
  set3(u->right, basis.right);
  set3(u->up, basis.up);
  set3(u->light, light);
  set3(u->grid_min, grid.min, object.header().voxel_size);
  set3(u->grid_max, grid.max);
  {
    const Bounds clip = clipBoxIn != nullptr ? *clipBoxIn : clipBox(object, lod);  // the CPU tracer's clip box
    const glm::vec3 clipMin = clip.min, clipMax = clip.max;
    set3(u->clip_min, clipMin);
    set3(u->clip_max, clipMax);
    // The CPU tracer's screen rectangle (projectedPixelRect): pixels outside it are background.
    float rect[4];
    projectedPixelRect(basis, clipMin, clipMax, rect);
    const float rx0 = rect[0], rx1 = rect[1], ry0 = rect[2], ry1 = rect[3];
    u->pix_rect[0] = rx0;
    u->pix_rect[1] = rx1;
    u->pix_rect[2] = ry0;
    u->pix_rect[3] = ry1;
  }
  u->cam[0] = basis.tan_half_fov_y;
  u->cam[1] = basis.aspect;
  u->cam[2] = lod.weight;
  u->cam[3] = shrinkScale(options.shrink, lod.weight);
  u->shade[0] = options.shading.ambient;
  u->shade[1] = options.shading.diffuse;
  u->shade[2] = 2.0f * basis.tan_half_fov_y / static_cast<float>(basis.height);
  u->size[0] = basis.width;
  u->size[1] = basis.height;
  u->size[2] = lod.drawn_level;
  u->size[3] = object.fileFinestLevel();  // the cell-size scale: a streamed object's resident finest may be coarser
  u->mode[0] = lod.transition ? 1u : 0u;
  u->mode[1] = options.transition == Transition::Center ? 1u : 0u;
  // fracFor's `across`: 0 about the centre, 1 full extent (AlongFade), 2 toward the parent's centre.
  u->mode[3] = options.transition != Transition::Paper       ? 0u
               : options.shape == ShrinkShape::AlongFade     ? 1u
               : options.shape == ShrinkShape::Clustered     ? 2u
                                                             : 0u;
  u->extra[0] = static_cast<std::uint32_t>(options.background[0]) |
                (static_cast<std::uint32_t>(options.background[1]) << 8) |
                (static_cast<std::uint32_t>(options.background[2]) << 16);
  u->extra[1] = options.count_voxels ? 1u : 0u;
  u->extra[2] = options.shading.two_sided ? 1u : 0u;
}


// The CPU tracers' node-LOD setup (cpu_trace.h initNodeLod, so the thresholds are the same bit
// for bit) into the shader's uniforms: per level the cell edges and the squared distance within
// which a node is descended (or, at the level above the finest, draws the finest level without
// transition), and whether every node of the level is; the eye from the grid's corner; the lambda
// function with a's integer part apart. Also the root's split and the clip box initNodeLod sets.
void fillNodeUniforms(const SvoObject& object, const RenderOptions& options, const glm::vec3& eye, NodeUniforms* u,
                      NodeFrame* f) {
  *u = NodeUniforms{};
  const NodeLod& fn = options.node_lod;
  runtime::detail::Context cx;
  const Bounds grid = object.gridBounds();
  cx.gridMin = grid.min;
  cx.gridMax = grid.max;
  runtime::detail::NodeCx n;
  runtime::detail::initNodeLod(object, options, eye, &n, &cx);
  const std::uint32_t levelCount = n.levelCount;
  const bool nearest = options.rounding == Rounding::Nearest;
  std::uint32_t always = 0;
  for (std::uint32_t l = 0; l < format::kMaxLevels; ++l) {
    set3(u->cell[l], n.cell[l], n.near2[l]);
    if (n.always[l]) always |= 1u << l;
  }
  u->node[0] = fn.form == NodeLodForm::Log2 ? 0u : fn.form == NodeLodForm::Linear ? 1u : 2u;
  u->node[1] = always;
  u->node[2] = levelCount;
  u->node[3] = options.transition == Transition::Paper ? 0u : options.transition == Transition::Center ? 1u : 2u;
  u->opt[0] = options.shrink == ShrinkCurve::Linear ? 1u : 0u;
  u->opt[1] = nearest ? 1u : 0u;
  set3(u->eye, n.eye);
  // a = floor(a) + frac (a is finite: validateOptions): the shader adds the distance term to
  // frac only. |floor(a)| beyond 1e30 (far past the 16 levels) is held there, which draws the
  // same levels; frac is kept below 1 where rounding to float would reach it.
  const double aInt = std::clamp(std::floor(fn.a), -1e30, 1e30);
  const float aFrac = std::min(static_cast<float>(fn.a - std::floor(fn.a)), std::nextafter(1.0f, 0.0f));
  u->fn[0] = static_cast<float>(aInt);
  u->fn[1] = aFrac;
  u->fn[2] = static_cast<float>(std::min(fn.b, static_cast<double>(std::numeric_limits<float>::max())));
  f->root = cx.lod;
  f->clip.min = cx.clipMin;
  f->clip.max = cx.clipMax;
}

std::string NodeCut::init() {
  if (prog_ != 0) return {};
  return compileProgram({{GL_COMPUTE_SHADER, {shaders::kCommon, shaders::kNodeLodOn, shaders::kNodeLod,
                                              shaders::kNodeCutCompute}}},
                        "node cut", &prog_);
}

void NodeCut::destroy() {
  if (prog_ != 0) glDeleteProgram(prog_);
  GLuint bufs[] = {state_, groups_};
  for (GLuint b : bufs)
    if (b != 0) glDeleteBuffers(1, &b);
  prog_ = state_ = groups_ = 0;
  state_bytes_ = groups_bytes_ = 0;
}

std::uint64_t NodeCut::parentNodes(const GpuObject& o) {
  std::uint64_t n = 0;
  for (std::uint32_t l = 0; l + 1 < o.levels; ++l) n += o.nodes[l];
  return n;
}

std::string NodeCut::check(const GpuObject& o, GLint max_ssbo) {
  const std::uint64_t nodes = parentNodes(o);
  if (8 * nodes >= 0xFFFFFFFFull || listBytes(o) > static_cast<std::uint64_t>(max_ssbo))
    return "the node-granular box list of an object with " + std::to_string(nodes) +
           " parent nodes needs 8 bytes for each of up to " + std::to_string(8 * nodes) +
           " boxes, past 32-bit box indices or this GPU's storage-block limit of " + std::to_string(max_ssbo) +
           " bytes (render with the compute pipeline)";
  return {};
}

void ensureBuffer(GLuint* buffer, std::uint64_t* bytes, std::uint64_t need) {
  need = std::max<std::uint64_t>(align16(need), 16);
  if (*buffer != 0 && *bytes >= need) return;
  if (*buffer != 0) glDeleteBuffers(1, buffer);
  *buffer = makeBuffer(need, nullptr);
  *bytes = need;
}

void NodeCut::build(const GpuObject& o, GLuint list, GLintptr list_offset, GLuint command, GLintptr command_offset) {
  const std::uint64_t nodes = parentNodes(o);
  const std::uint64_t groups = (nodes + 255) / 256;
  ensureBuffer(&state_, &state_bytes_, 8 * nodes);
  ensureBuffer(&groups_, &groups_bytes_, 4 * groups);
  // Earlier draws may still read the list and command this overwrites.
  glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT | GL_COMMAND_BARRIER_BIT);
  glUseProgram(prog_);
  glBindBufferRange(GL_SHADER_STORAGE_BUFFER, kBindBoxes, list, list_offset,
                    static_cast<GLsizeiptr>(std::max<std::uint64_t>(listBytes(o), 16)));
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindCutState, state_);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindCutGroups, groups_);
  glBindBufferRange(GL_SHADER_STORAGE_BUFFER, kBindCutCommand, command, command_offset, 20);
  // Passes 0 and 2 as rows of at most 65535 workgroups (the smallest count GL guarantees).
  const std::uint64_t g = std::max<std::uint64_t>(groups, 1);
  const GLuint gx = static_cast<GLuint>(std::min<std::uint64_t>(g, 65535));
  const GLuint gy = static_cast<GLuint>((g + gx - 1) / gx);
  glUniform1ui(1, static_cast<GLuint>(nodes));
  glUniform1ui(2, gx);
  glUniform1ui(0, 0u);
  glDispatchCompute(gx, gy, 1);
  glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT);
  glUniform1ui(0, 1u);
  glDispatchCompute(1, 1, 1);
  glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT);
  glUniform1ui(0, 2u);
  glDispatchCompute(gx, gy, 1);
  glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT | GL_COMMAND_BARRIER_BIT);
}

}  // namespace svo::runtime::gl::detail
