// Brick triangle files: the plan writes each brick's triangles beside the manifest, a brick job
// reads only its own (svo/bake/brick.h, docs/BAKE.md "Brick triangle files").
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>

#include "svo/bake/brick.h"
#include "svo/format/format.h"

namespace svo::bake {
namespace {

constexpr char kSceneMagic[8] = {'\x89', 'S', 'V', 'O', 'S', 'C', 'N', '\n'};
constexpr char kTriMagic[8] = {'\x89', 'S', 'V', 'O', 'T', 'R', 'I', '\n'};
constexpr std::uint32_t kTriVersion = 1;
constexpr std::uint32_t kHasNormals = 1, kHasColors = 2, kHasUvs = 4;
constexpr std::size_t kTriHeader = 12;                // magic, version
constexpr std::size_t kTriTrailer = 8 + 4 + 4 + 8 + 8 + 8 + 8;  // key index level code count scene hash
constexpr std::size_t kMaxName = 4096;

void putU32(std::vector<std::uint8_t>* o, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) o->push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
void putU64(std::vector<std::uint8_t>* o, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) o->push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
void putF32(std::vector<std::uint8_t>* o, float f) {
  std::uint32_t v;
  std::memcpy(&v, &f, 4);
  putU32(o, v);
}
void putString(std::vector<std::uint8_t>* o, const std::string& s) {
  const std::size_t n = std::min(s.size(), kMaxName);
  putU32(o, static_cast<std::uint32_t>(n));
  o->insert(o->end(), s.begin(), s.begin() + static_cast<std::ptrdiff_t>(n));
}

// Bounds-checked little-endian reads; a failed read clears ok and returns 0.
struct In {
  const std::uint8_t* p;
  std::size_t left;
  bool ok = true;
  bool need(std::size_t n) {
    if (!ok || n > left) ok = false;
    return ok;
  }
  std::uint32_t u32() {
    if (!need(4)) return 0;
    std::uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= std::uint32_t{p[i]} << (8 * i);
    p += 4;
    left -= 4;
    return v;
  }
  std::uint64_t u64() {
    const std::uint64_t lo = u32();
    return lo | (std::uint64_t{u32()} << 32);
  }
  float f32() {
    const std::uint32_t v = u32();
    float f;
    std::memcpy(&f, &v, 4);
    return f;
  }
  bool str(std::string* s) {
    const std::uint32_t n = u32();
    if (n > kMaxName || !need(n)) return ok = false;
    s->assign(reinterpret_cast<const char*>(p), n);
    p += n;
    left -= n;
    return true;
  }
};

std::uint64_t readU64(const std::uint8_t* p) {
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= std::uint64_t{p[i]} << (8 * i);
  return v;
}

std::uint32_t partFlags(const MeshPart& p) {
  return (p.normals.empty() ? 0u : kHasNormals) | (p.colors.empty() ? 0u : kHasColors) | (p.uvs.empty() ? 0u : kHasUvs);
}

std::size_t recordBytes(std::uint32_t flags) {
  return 8 + 4 + 36 + ((flags & kHasNormals) ? 36 : 0) + ((flags & kHasColors) ? 48 : 0) + ((flags & kHasUvs) ? 24 : 0);
}

std::string hex(std::uint64_t v) {
  char b[17];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(v));
  return b;
}

}  // namespace

void serializeBrickSceneFile(const Scene& scene, const BrickSceneInfo& info, std::vector<std::uint8_t>* out) {
  // assign, not clear + insert: GCC 12 at -O3 warns (falsely) of an overflow on the latter.
  out->assign(kSceneMagic, kSceneMagic + 8);
  putU32(out, kTriVersion);
  putU64(out, info.key);
  putU64(out, info.whole_triangles);
  putU64(out, info.whole_degenerate);
  putU32(out, static_cast<std::uint32_t>(scene.parts.size()));
  putU32(out, static_cast<std::uint32_t>(scene.materials.size()));
  putU32(out, static_cast<std::uint32_t>(scene.textures.size()));
  for (const MeshPart& p : scene.parts) {
    putString(out, p.name);
    putU32(out, static_cast<std::uint32_t>(p.material));
    putU32(out, partFlags(p));
  }
  for (const Material& m : scene.materials) {
    for (int k = 0; k < 4; ++k) putF32(out, m.base_color[k]);
    putU32(out, static_cast<std::uint32_t>(m.texture));
    putString(out, m.name);
  }
  for (const Texture& t : scene.textures) {
    putU32(out, static_cast<std::uint32_t>(t.width));
    putU32(out, static_cast<std::uint32_t>(t.height));
    putU32(out, static_cast<std::uint32_t>(t.wrap_s));
    putU32(out, static_cast<std::uint32_t>(t.wrap_t));
    putString(out, t.name);
    putU64(out, t.rgba.size());
    out->insert(out->end(), t.rgba.begin(), t.rgba.end());
  }
  putU64(out, fnv1a64(out->data(), out->size()));
}

// ---- BrickTriangleWriter ------------------------------------------------------------------------

BrickTriangleWriter::BrickTriangleWriter(std::string dir, std::string stem, const BrickSceneInfo& info,
                                         std::uint32_t level, std::size_t buffer_bytes)
    : dir_(std::move(dir)), stem_(std::move(stem)), info_(info), level_(level),
      buffer_bytes_(std::max<std::size_t>(buffer_bytes, 1024)) {}

BrickTriangleWriter::~BrickTriangleWriter() {
  if (done_) return;
  std::error_code ec;
  for (const auto& f : files_) std::filesystem::remove(tempName(f.first), ec);
}

std::string BrickTriangleWriter::tempName(std::uint64_t code) const {
  return (std::filesystem::path(dir_) / (stem_ + ".tris-" + hex(code) + ".svot.tmp")).string();
}

Error BrickTriangleWriter::add(const std::vector<std::uint64_t>& codes, std::uint64_t index, std::uint32_t part,
                               const std::array<float, 3>* positions, const std::array<float, 3>* normals,
                               const std::array<float, 4>* colors, const std::array<float, 2>* uvs) {
  if (codes.empty()) return Error::ok();
  const std::uint64_t offset = buf_.size();
  putU64(&buf_, index);
  putU32(&buf_, part);
  for (int v = 0; v < 3; ++v)
    for (int k = 0; k < 3; ++k) putF32(&buf_, positions[v][k]);
  if (normals)
    for (int v = 0; v < 3; ++v)
      for (int k = 0; k < 3; ++k) putF32(&buf_, normals[v][k]);
  if (colors)
    for (int v = 0; v < 3; ++v)
      for (int k = 0; k < 4; ++k) putF32(&buf_, colors[v][k]);
  if (uvs)
    for (int v = 0; v < 3; ++v)
      for (int k = 0; k < 2; ++k) putF32(&buf_, uvs[v][k]);
  // The record once, a span per brick.
  for (const std::uint64_t c : codes) spans_.push_back({c, offset});
  if (buf_.size() + spans_.size() * sizeof(spans_[0]) >= buffer_bytes_) return flush();
  return Error::ok();
}

Error BrickTriangleWriter::flush() {
  // Records of one brick in triangle order (stable), bricks in code order: the files' bytes do
  // not depend on where the flushes fall.
  std::vector<std::size_t> order(spans_.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return spans_[a].first < spans_[b].first; });
  // Record ends: the next record's offset (spans of one record share it).
  std::vector<std::uint8_t> out;
  for (std::size_t i = 0; i < order.size();) {
    const std::uint64_t code = spans_[order[i]].first;
    out.clear();
    auto it = files_.find(code);
    const bool fresh = it == files_.end();
    if (fresh) {
      out.insert(out.end(), kTriMagic, kTriMagic + 8);
      putU32(&out, kTriVersion);
      it = files_.emplace(code, Open{kFnv1aOffset, 0, 0}).first;
    }
    std::size_t j = i;
    for (; j < order.size() && spans_[order[j]].first == code; ++j) {
      const std::size_t s = order[j];
      const std::uint64_t begin = spans_[s].second;
      // The record's end: the first span after s with another offset, else the buffer's end.
      std::uint64_t end = buf_.size();
      for (std::size_t k = s + 1; k < spans_.size(); ++k) {
        if (spans_[k].second != begin) {
          end = spans_[k].second;
          break;
        }
      }
      out.insert(out.end(), buf_.begin() + static_cast<std::ptrdiff_t>(begin), buf_.begin() + static_cast<std::ptrdiff_t>(end));
      ++it->second.count;
    }
    const std::string name = tempName(code);
    std::FILE* f = std::fopen(name.c_str(), fresh ? "wb" : "ab");
    if (!f) return Error::make(ErrorCode::IoError, name + ": cannot write: " + std::strerror(errno));
    const bool ok = std::fwrite(out.data(), 1, out.size(), f) == out.size();
    const bool closed = std::fclose(f) == 0;
    if (!ok || !closed) return Error::make(ErrorCode::IoError, name + ": write failed (disk full?)");
    it->second.hash = fnv1a64(out.data(), out.size(), it->second.hash);
    it->second.bytes += out.size();
    i = j;
  }
  buf_.clear();
  spans_.clear();
  return Error::ok();
}

Error BrickTriangleWriter::finish(const BrickPlan& plan, std::vector<std::string>* names) {
  if (Error e = flush()) return e;
  if (plan.codes.size() != files_.size()) {
    return Error::make(ErrorCode::Internal, "the plan lists " + std::to_string(plan.codes.size()) +
                                                " bricks, the triangle pass reached " + std::to_string(files_.size()));
  }
  names->clear();
  std::vector<std::string> done;
  auto undo = [&] {
    std::error_code ec;
    for (const std::string& d : done) std::filesystem::remove(d, ec);
  };
  for (std::size_t i = 0; i < plan.codes.size(); ++i) {
    const auto it = files_.find(plan.codes[i]);
    if (it == files_.end() || it->second.count != plan.triangles[i]) {
      undo();
      return Error::make(ErrorCode::Internal, "brick " + std::to_string(i) + ": the triangle pass disagrees with the plan");
    }
    std::vector<std::uint8_t> t;
    putU64(&t, info_.key);
    putU32(&t, static_cast<std::uint32_t>(i));
    putU32(&t, level_);
    putU64(&t, plan.codes[i]);
    putU64(&t, it->second.count);
    putU64(&t, scene_checksum_);
    putU64(&t, fnv1a64(t.data(), t.size(), it->second.hash));
    const std::string tmp = tempName(plan.codes[i]);
    std::FILE* f = std::fopen(tmp.c_str(), "ab");
    bool ok = f != nullptr;
    if (f) {
      ok = std::fwrite(t.data(), 1, t.size(), f) == t.size();
      ok = std::fclose(f) == 0 && ok;
    }
    char suffix[32];
    std::snprintf(suffix, sizeof suffix, ".tris-%05zu.svot", i);
    const std::string name = stem_ + suffix;
    const std::string path = (std::filesystem::path(dir_) / name).string();
    std::error_code ec;
    if (ok) std::filesystem::rename(tmp, path, ec);
    if (!ok || ec) {
      undo();
      return Error::make(ErrorCode::IoError, (ok ? path : tmp) + ": cannot write the brick triangle file");
    }
    done.push_back(path);
    names->push_back(name);
  }
  done_ = true;
  return Error::ok();
}

// ---- The files of a scene in memory -------------------------------------------------------------

Error writeBrickTriangleFiles(const Scene& scene, const BrickPlan& plan, const BrickSceneInfo& info_in,
                              const std::string& dir, const std::string& stem, std::string* scene_file,
                              std::vector<std::string>* names, std::size_t buffer_bytes) {
  BrickSceneInfo info = info_in;
  BrickTriangleWriter writer(dir, stem, info, plan.level, buffer_bytes);
  BrickPass pass(plan.bake, plan.level, ~std::uint64_t{0});
  std::vector<std::uint64_t> codes;
  bool degenerate = false;
  std::uint64_t index = 0;
  for (std::size_t pi = 0; pi < scene.parts.size(); ++pi) {
    const MeshPart& part = scene.parts[pi];
    const std::size_t nv = part.positions.size();
    for (const auto& t : part.triangles) {
      if (t[0] >= nv || t[1] >= nv || t[2] >= nv) return Error::make(ErrorCode::InvalidInput, "a triangle index is out of range");
      if (Error e = pass.add(part.positions[t[0]], part.positions[t[1]], part.positions[t[2]], &codes, &degenerate)) return e;
      const std::uint64_t i = index++;
      if (codes.empty()) continue;
      std::array<float, 3> p[3], n[3];
      std::array<float, 4> c[3];
      std::array<float, 2> uv[3];
      for (int v = 0; v < 3; ++v) {
        p[v] = part.positions[t[v]];
        if (!part.normals.empty()) n[v] = part.normals[t[v]];
        if (!part.colors.empty()) c[v] = part.colors[t[v]];
        if (!part.uvs.empty()) uv[v] = part.uvs[t[v]];
      }
      if (Error e = writer.add(codes, i, static_cast<std::uint32_t>(pi), p, part.normals.empty() ? nullptr : n,
                               part.colors.empty() ? nullptr : c, part.uvs.empty() ? nullptr : uv)) {
        return e;
      }
    }
  }
  info.whole_triangles = pass.kept();
  info.whole_degenerate = pass.degenerate();
  return finishBrickTriangleFiles(&writer, scene, info, dir, stem, plan, names, scene_file);
}

Error finishBrickTriangleFiles(BrickTriangleWriter* writer, const Scene& scene, const BrickSceneInfo& info,
                               const std::string& dir, const std::string& stem, const BrickPlan& plan,
                               std::vector<std::string>* names, std::string* scene_file) {
  std::vector<std::uint8_t> bytes;
  serializeBrickSceneFile(scene, info, &bytes);
  writer->setSceneChecksum(readU64(bytes.data() + bytes.size() - 8));
  *scene_file = stem + ".scene.svot";
  const std::string scenePath = (std::filesystem::path(dir) / *scene_file).string();
  if (format::Error e = format::writeFileAtomic(scenePath, bytes.data(), bytes.size())) {
    return Error::make(ErrorCode::IoError, e.message);
  }
  if (Error e = writer->finish(plan, names)) {
    std::error_code ec;
    std::filesystem::remove(scenePath, ec);
    return e;
  }
  return Error::ok();
}

// ---- The brick job's Scene ------------------------------------------------------------------------

Error loadBrickScene(const std::uint8_t* sd, std::size_t ss, const std::uint8_t* td, std::size_t ts,
                     const BrickTriangleExpect& expect, Scene* out) {
  auto badScene = [](const std::string& why) { return Error::make(ErrorCode::InvalidInput, "scene file: " + why); };
  auto badTri = [](const std::string& why) { return Error::make(ErrorCode::InvalidInput, "triangle file: " + why); };
  // The scene file.
  if (ss < 8 || std::memcmp(sd, kSceneMagic, 8) != 0) return badScene("wrong magic (not a brick scene file)");
  if (ss < 8 + 4 + 8) return badScene("truncated");
  In s{sd + 8, ss - 8};
  const std::uint32_t sv = s.u32();
  if (sv != kTriVersion) return badScene("version " + std::to_string(sv) + ", this svo-bake reads version " + std::to_string(kTriVersion));
  const std::uint64_t sceneHash = readU64(sd + ss - 8);
  if (fnv1a64(sd, ss - 8) != sceneHash) return badScene("checksum mismatch (truncated or corrupted)");
  s.left -= 8;
  Scene scene;
  const std::uint64_t key = s.u64();
  scene.whole_scene_triangles = s.u64();
  scene.whole_scene_degenerate = s.u64();
  const std::uint32_t np = s.u32(), nm = s.u32(), nt = s.u32();
  if (!s.ok) return badScene("truncated header");
  if (key != expect.key) return badScene("belongs to another plan (key " + hex(key) + ", the manifest has " + hex(expect.key) + ")");
  // Each part, material and texture takes at least 12 bytes: counts the file cannot hold are
  // refused before anything is allocated.
  if (std::uint64_t{np} + nm + nt > s.left / 12) return badScene("counts exceed the file");
  std::vector<std::uint32_t> flags(np);
  std::vector<MeshPart> parts(np);
  for (std::uint32_t i = 0; i < np; ++i) {
    if (!s.str(&parts[i].name)) return badScene("truncated part table");
    parts[i].material = static_cast<int>(s.u32());
    flags[i] = s.u32();
    if (!s.ok) return badScene("truncated part table");
    if (parts[i].material < -1 || parts[i].material >= static_cast<int>(nm)) return badScene("part " + std::to_string(i) + ": material out of range");
    if (flags[i] > 7) return badScene("part " + std::to_string(i) + ": unknown attribute flags");
  }
  scene.materials.resize(nm);
  for (std::uint32_t i = 0; i < nm; ++i) {
    Material& m = scene.materials[i];
    for (int k = 0; k < 4; ++k) m.base_color[k] = s.f32();
    m.texture = static_cast<int>(s.u32());
    if (!s.str(&m.name)) return badScene("truncated material table");
    for (const float c : m.base_color)
      if (!std::isfinite(c)) return badScene("material " + std::to_string(i) + ": non-finite base colour");
    if (m.texture < -1 || m.texture >= static_cast<int>(nt)) return badScene("material " + std::to_string(i) + ": texture out of range");
  }
  scene.textures.resize(nt);
  for (std::uint32_t i = 0; i < nt; ++i) {
    Texture& t = scene.textures[i];
    const std::uint32_t w = s.u32(), h = s.u32();
    t.wrap_s = static_cast<int>(s.u32());
    t.wrap_t = static_cast<int>(s.u32());
    if (!s.str(&t.name)) return badScene("truncated texture table");
    const std::uint64_t n = s.u64();
    if (!s.ok || w == 0 || h == 0 || w > 65536 || h > 65536 || n != std::uint64_t{w} * h * 4 || !s.need(n)) {
      return badScene("texture " + std::to_string(i) + ": bad size or truncated");
    }
    t.width = static_cast<int>(w);
    t.height = static_cast<int>(h);
    t.rgba.assign(s.p, s.p + n);
    s.p += n;
    s.left -= n;
  }
  if (!s.ok) return badScene("truncated");
  if (s.left != 0) return badScene(std::to_string(s.left) + " trailing bytes");

  // The triangle file.
  if (ts < 8 || std::memcmp(td, kTriMagic, 8) != 0) return badTri("wrong magic (not a brick triangle file)");
  if (ts < kTriHeader + kTriTrailer) return badTri("truncated");
  In t{td + 8, 4};
  const std::uint32_t tv = t.u32();
  if (tv != kTriVersion) return badTri("version " + std::to_string(tv) + ", this svo-bake reads version " + std::to_string(kTriVersion));
  if (fnv1a64(td, ts - 8) != readU64(td + ts - 8)) return badTri("checksum mismatch (truncated or corrupted)");
  In tr{td + ts - kTriTrailer, kTriTrailer - 8};
  const std::uint64_t tkey = tr.u64();
  const std::uint32_t tindex = tr.u32(), tlevel = tr.u32();
  const std::uint64_t tcode = tr.u64(), count = tr.u64(), tscene = tr.u64();
  if (tkey != expect.key) return badTri("belongs to another plan (key " + hex(tkey) + ", the manifest has " + hex(expect.key) + ")");
  if (tindex != expect.index || tlevel != expect.level || tcode != expect.code) {
    return badTri("holds brick " + std::to_string(tindex) + " (level " + std::to_string(tlevel) + ", code " +
                  std::to_string(tcode) + "), not brick " + std::to_string(expect.index) + " (level " +
                  std::to_string(expect.level) + ", code " + std::to_string(expect.code) + ")");
  }
  if (tscene != sceneHash) return badTri("was written with another scene file (its checksum differs)");
  if (count != expect.triangles) {
    return badTri(std::to_string(count) + " triangles, the manifest lists " + std::to_string(expect.triangles));
  }
  if (count == 0 || count > (ts - kTriHeader - kTriTrailer) / recordBytes(0)) return badTri("triangle count does not fit the file");
  // Each part's triangle count first, so that its arrays are allocated once at their size: a
  // brick's Scene is most of what a brick holds, and growing by doubling could take twice that.
  std::vector<std::uint64_t> perPart(np, 0);
  {
    In q{td + kTriHeader, ts - kTriHeader - kTriTrailer};
    for (std::uint64_t k = 0; k < count && q.need(12); ++k) {
      q.p += 8;
      q.left -= 8;
      const std::uint32_t part = q.u32();
      if (part >= np || !q.need(recordBytes(flags[part]) - 12)) break;  // refused below
      q.p += recordBytes(flags[part]) - 12;
      q.left -= recordBytes(flags[part]) - 12;
      ++perPart[part];
    }
  }
  In r{td + kTriHeader, ts - kTriHeader - kTriTrailer};
  std::vector<std::uint32_t> partOf;  // brick part -> source part
  std::vector<int> brickPart(np, -1);
  bool first = true;
  std::uint64_t last = 0;
  for (std::uint64_t k = 0; k < count; ++k) {
    const std::uint64_t index = r.u64();
    const std::uint32_t part = r.u32();
    if (!r.ok) return badTri("truncated at triangle " + std::to_string(k));
    if (part >= np) return badTri("triangle " + std::to_string(k) + ": part " + std::to_string(part) + " out of range");
    if (!first && index <= last) return badTri("triangle " + std::to_string(k) + ": scene indices not ascending");
    if (index >= scene.whole_scene_triangles + scene.whole_scene_degenerate) {
      return badTri("triangle " + std::to_string(k) + ": scene index beyond the scene's triangles");
    }
    first = false;
    last = index;
    if (!r.need(recordBytes(flags[part]) - 12)) return badTri("truncated at triangle " + std::to_string(k));
    if (brickPart[part] < 0) {
      brickPart[part] = static_cast<int>(scene.parts.size());
      scene.parts.emplace_back();
      MeshPart& p = scene.parts.back();
      p.name = parts[part].name;
      p.material = parts[part].material;
      const std::size_t n = static_cast<std::size_t>(perPart[part]);
      p.positions.reserve(3 * n);
      if (flags[part] & kHasNormals) p.normals.reserve(3 * n);
      if (flags[part] & kHasColors) p.colors.reserve(3 * n);
      if (flags[part] & kHasUvs) p.uvs.reserve(3 * n);
      p.triangles.reserve(n);
      partOf.push_back(part);
    }
    MeshPart& p = scene.parts[static_cast<std::size_t>(brickPart[part])];
    const auto base = static_cast<std::uint32_t>(p.positions.size());
    bool finite = true;
    auto f = [&] {
      const float v = r.f32();
      finite = finite && std::isfinite(v);
      return v;
    };
    for (int v = 0; v < 3; ++v) p.positions.push_back({f(), f(), f()});
    if (flags[part] & kHasNormals)
      for (int v = 0; v < 3; ++v) p.normals.push_back({f(), f(), f()});
    bool inUnit = true;
    if (flags[part] & kHasColors) {
      for (int v = 0; v < 3; ++v) {
        p.colors.push_back({f(), f(), f(), f()});
        for (const float c : p.colors.back()) inUnit = inUnit && c >= 0.0f && c <= 1.0f;
      }
    }
    if (flags[part] & kHasUvs)
      for (int v = 0; v < 3; ++v) p.uvs.push_back({f(), f()});
    if (!finite || !inUnit) return badTri("triangle " + std::to_string(k) + ": a non-finite value or a colour outside [0,1]");
    p.triangles.push_back({base, base + 1, base + 2});
  }
  if (!r.ok) return badTri("truncated");
  if (r.left != 0) return badTri(std::to_string(r.left) + " trailing bytes");
  scene.stats.triangles = count;
  *out = std::move(scene);
  return Error::ok();
}

}  // namespace svo::bake
