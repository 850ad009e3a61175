// subdivide.cpp: uniform Loop subdivision through OpenMesh's LoopT (svo/bake/subdivide.h): the
// TriangleMesh welded and built into an OpenMesh halfedge mesh (faces it cannot hold dropped),
// budgets checked from the exact counts every step will have, then one LoopT step at a time
// with the colours carried along; and the binary PLY writer for the result.
// GCC 12 reports -Wmaybe-uninitialized inside OpenMesh's property vectors (as in
// import_openmesh.cpp; the flow analysis runs after inlining, past the system-header exemption).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include "svo/bake/subdivide.h"

#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Tools/Subdivider/Uniform/LoopT.hh>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <new>
#include <stdexcept>
#include <unordered_map>

#include "openmesh_log.h"
#include "svo/bake/voxelize.h"
#include "svo/format/format.h"

namespace svo::bake {
namespace {

struct Traits : public OpenMesh::DefaultTraits {
  using Point = OpenMesh::Vec3f;
  using Normal = OpenMesh::Vec3f;
};
using Mesh = OpenMesh::TriMesh_ArrayKernelT<Traits>;

constexpr int kMaxSteps = 16;  // 4^16 * 1 triangle is already 2^32, past every index type
// Face counts past this are not stepped further: the edge and byte counts would overflow.
constexpr std::uint64_t kCountLimit = std::uint64_t{1} << 50;

// Counts of a triangle mesh before and after Loop steps: every edge gains a vertex and splits in
// two, every face gains three inner edges and splits in four.
struct Counts {
  std::uint64_t v = 0, e = 0, f = 0;
  Counts next() const { return {v + e, 2 * e + 3 * f, 4 * f}; }
};


// Bit pattern of a position with -0 made +0, so that welding merges exactly the equal positions
// (also the key of a face's sorted corner indices).
struct PositionKey {
  std::uint32_t bits[3];
  bool operator==(const PositionKey& o) const {
    return bits[0] == o.bits[0] && bits[1] == o.bits[1] && bits[2] == o.bits[2];
  }
};
struct PositionHash {
  std::size_t operator()(const PositionKey& k) const {
    std::uint64_t h = 1469598103934665603ull;
    for (std::uint32_t b : k.bits) h = (h ^ b) * 1099511628211ull;
    return static_cast<std::size_t>(h ^ (h >> 29));
  }
};
PositionKey keyOf(const std::array<float, 3>& p) {
  PositionKey k{};
  for (int i = 0; i < 3; ++i) {
    const float v = p[i] == 0.0f ? 0.0f : p[i];
    std::memcpy(&k.bits[i], &v, 4);
  }
  return k;
}

std::string plural(std::uint64_t n, const char* one, const char* many) {
  return std::to_string(n) + " " + (n == 1 ? one : many);
}

// The welded, built halfedge mesh and the colours of its vertices (empty when none).
struct Built {
  Mesh mesh;
  std::vector<std::array<float, 4>> colors;
};

std::uint64_t edgeKey(std::uint32_t a, std::uint32_t b) {
  return a < b ? (std::uint64_t{a} << 32 | b) : (std::uint64_t{b} << 32 | a);
}

constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();

// Makes `in` a mesh OpenMesh's halfedge structure can hold, in order (each step deterministic:
// file order decides, hash maps are only looked up):
//   1. vertices at bit-identical positions welded into the first; triangles with two corners
//      welded together dropped;
//   2. a face that would be the third on an edge dropped;
//   3. each edge-connected component oriented like the majority of its faces (the others turned
//      over; a tie keeps the first face's orientation);
//   4. a vertex where fans of faces meet that share no edge there (a non-manifold vertex) split:
//      the fan of its first face keeps it, every other fan gets its own copy;
//   5. faces OpenMesh still refuses (only a non-orientable component leaves any) dropped, and the
//      mesh rebuilt without them and without the vertices no face uses.
Error build(const std::string& name, const TriangleMesh& in, Built* out, SubdivideStats* stats) {
  const std::size_t nv = in.positions.size();
  const bool colors = !in.colors.empty();
  // 1. Weld: rep[i] is the first vertex with i's position.
  std::vector<std::uint32_t> rep(nv);
  {
    std::unordered_map<PositionKey, std::uint32_t, PositionHash> first;
    first.reserve(nv);
    for (std::size_t i = 0; i < nv; ++i) {
      const auto it = first.emplace(keyOf(in.positions[i]), static_cast<std::uint32_t>(i)).first;
      rep[i] = it->second;
      if (it->second != i) ++stats->welded_vertices;
    }
  }
  std::vector<std::array<std::uint32_t, 3>> tris;
  tris.reserve(in.triangles.size());
  std::uint64_t collapsed = 0;
  for (const auto& t : in.triangles) {
    const std::array<std::uint32_t, 3> w{rep[t[0]], rep[t[1]], rep[t[2]]};
    if (w[0] == w[1] || w[1] == w[2] || w[0] == w[2]) {
      ++collapsed;
      continue;
    }
    tris.push_back(w);
  }
  if (collapsed > 0) {
    stats->warnings.push_back(name + ": " + plural(collapsed, "triangle has", "triangles have") +
                              " two corners at the same position; left out");
  }

  // 2. At most two faces per edge.
  std::vector<std::array<std::uint32_t, 3>> faces;
  faces.reserve(tris.size());
  std::uint64_t third = 0, duplicates = 0;
  std::int64_t first_third = -1;
  {
    std::unordered_map<std::uint64_t, std::uint8_t> uses;
    uses.reserve(tris.size() * 3 / 2 + 1);
    std::unordered_map<PositionKey, char, PositionHash> seen;  // sorted corner triples
    seen.reserve(tris.size());
    for (std::size_t t = 0; t < tris.size(); ++t) {
      const auto& w = tris[t];
      PositionKey corners{{w[0], w[1], w[2]}};
      std::sort(std::begin(corners.bits), std::end(corners.bits));
      if (!seen.emplace(corners, 0).second) {
        ++duplicates;
        continue;
      }
      bool ok = true;
      for (int k = 0; k < 3; ++k) {
        const auto it = uses.find(edgeKey(w[k], w[(k + 1) % 3]));
        if (it != uses.end() && it->second >= 2) ok = false;
      }
      if (!ok) {
        if (first_third < 0) first_third = static_cast<std::int64_t>(t);
        ++third;
        continue;
      }
      for (int k = 0; k < 3; ++k) ++uses[edgeKey(w[k], w[(k + 1) % 3])];
      faces.push_back(w);
    }
  }
  tris = {};
  if (duplicates > 0) {
    stats->warnings.push_back(name + ": " + plural(duplicates, "face repeats", "faces repeat") +
                              " the corners of an earlier face; left out");
  }
  if (third > 0) {
    stats->warnings.push_back(name + ": " + plural(third, "face", "faces") + " (the first is triangle " +
                              std::to_string(first_third) +
                              " after welding) would be the third on an edge (a non-manifold edge); left out");
  }

  // 3. Orientation, component by component (breadth first from its first face).
  const std::size_t nf = faces.size();
  {
    std::unordered_map<std::uint64_t, std::array<std::uint32_t, 2>> on_edge;
    on_edge.reserve(nf * 3 / 2 + 1);
    for (std::size_t f = 0; f < nf; ++f) {
      for (int k = 0; k < 3; ++k) {
        auto& slot = on_edge.try_emplace(edgeKey(faces[f][k], faces[f][(k + 1) % 3]),
                                         std::array<std::uint32_t, 2>{kNone, kNone}).first->second;
        slot[slot[0] == kNone ? 0 : 1] = static_cast<std::uint32_t>(f);
      }
    }
    std::vector<std::int8_t> flip(nf, -1);  // -1 not reached yet, 0 kept, 1 turned over
    std::vector<std::uint32_t> queue;
    for (std::size_t seed = 0; seed < nf; ++seed) {
      if (flip[seed] >= 0) continue;
      ++stats->components;
      flip[seed] = 0;
      queue.assign(1, static_cast<std::uint32_t>(seed));
      for (std::size_t q = 0; q < queue.size(); ++q) {
        const std::uint32_t f = queue[q];
        for (int k = 0; k < 3; ++k) {
          const std::uint32_t a = faces[f][k], b = faces[f][(k + 1) % 3];
          const auto& slot = on_edge.find(edgeKey(a, b))->second;
          const std::uint32_t g = slot[0] == f ? slot[1] : slot[0];
          if (g == kNone) continue;
          // Consistent neighbours run their shared edge in opposite directions.
          bool same = false;
          for (int j = 0; j < 3; ++j) same = same || (faces[g][j] == a && faces[g][(j + 1) % 3] == b);
          if (flip[g] < 0) {
            flip[g] = static_cast<std::int8_t>(flip[f] ^ (same ? 1 : 0));
            queue.push_back(g);
          }
        }
      }
      std::size_t turned = 0;
      for (std::uint32_t f : queue) turned += static_cast<std::size_t>(flip[f]);
      const bool invert = 2 * turned > queue.size();
      for (std::uint32_t f : queue) {
        if ((flip[f] != 0) != invert) {
          std::swap(faces[f][1], faces[f][2]);
          ++stats->flipped_faces;
        }
      }
    }
  }
  if (stats->flipped_faces > 0) {
    stats->warnings.push_back(name + ": " + plural(stats->flipped_faces, "face was", "faces were") +
                              " turned over to agree with the orientation of the rest of their component");
  }

  // 4. Non-manifold vertices: source[id] is the input vertex whose position and colour vertex
  // id has (ids >= nv are the copies).
  std::vector<std::uint32_t> source(nv);
  for (std::size_t i = 0; i < nv; ++i) source[i] = static_cast<std::uint32_t>(i);
  {
    std::vector<std::uint32_t> start(nv + 1, 0);
    for (const auto& f : faces)
      for (std::uint32_t v : f) ++start[v + 1];
    for (std::size_t i = 0; i < nv; ++i) start[i + 1] += start[i];
    std::vector<std::uint32_t> incident(3 * nf), cursor(start.begin(), start.end() - 1);
    for (std::size_t f = 0; f < nf; ++f)
      for (std::uint32_t v : faces[f]) incident[cursor[v]++] = static_cast<std::uint32_t>(f);
    std::vector<std::pair<std::uint32_t, std::uint32_t>> around;  // (other corner, local face)
    std::vector<std::uint32_t> parent, fan_id;
    auto find = [&](std::uint32_t x) {
      while (parent[x] != x) x = parent[x] = parent[parent[x]];
      return x;
    };
    for (std::size_t v = 0; v < nv; ++v) {
      const std::uint32_t n = start[v + 1] - start[v];
      if (n < 2) continue;
      around.clear();
      for (std::uint32_t i = 0; i < n; ++i)
        for (std::uint32_t u : faces[incident[start[v] + i]])
          if (u != v) around.push_back({u, i});
      std::sort(around.begin(), around.end());
      parent.resize(n);
      for (std::uint32_t i = 0; i < n; ++i) parent[i] = i;
      for (std::size_t j = 1; j < around.size(); ++j)
        if (around[j].first == around[j - 1].first) parent[find(around[j].second)] = find(around[j - 1].second);
      const std::uint32_t keep = find(0);
      bool several = false;
      for (std::uint32_t i = 1; i < n && !several; ++i) several = find(i) != keep;
      if (!several) continue;
      ++stats->split_vertices;
      fan_id.assign(n, kNone);
      fan_id[keep] = static_cast<std::uint32_t>(v);
      for (std::uint32_t i = 0; i < n; ++i) {
        const std::uint32_t r = find(i);
        if (fan_id[r] == kNone) {
          fan_id[r] = static_cast<std::uint32_t>(source.size());
          source.push_back(static_cast<std::uint32_t>(v));
        }
        for (std::uint32_t& c : faces[incident[start[v] + i]])
          if (c == v) c = fan_id[r];
      }
    }
  }
  if (source.size() > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max())) {
    return Error::make(ErrorCode::OverBudget, name + ": more vertices than OpenMesh can index");
  }
  if (stats->split_vertices > 0) {
    stats->warnings.push_back(name + ": " + plural(stats->split_vertices, "vertex joins", "vertices join") +
                              " fans of faces that share no edge there (non-manifold); split into " +
                              plural(source.size() - nv + stats->split_vertices, "vertex", "vertices"));
  }

  // 5. Pass 1: which faces OpenMesh accepts, in order (a face it refuses changes nothing). Its
  // refusals ("complex edge", "complex vertex") go to omerr, captured and dropped here: the
  // warning below says the same per input.
  const std::size_t nids = source.size();
  auto point = [&](std::size_t id) {
    const auto& p = in.positions[source[id]];
    return Mesh::Point(p[0], p[1], p[2]);
  };
  std::vector<char> kept(nf, 0);
  std::uint64_t refused = 0;
  std::int64_t first_refused = -1;
  {
    Mesh probe;
    probe.reserve(nids, 3 * nf, nf);
    std::lock_guard<std::mutex> lock(detail::openMeshMutex());
    detail::CaptureOpenMeshLog capture;
    for (std::size_t id = 0; id < nids; ++id) probe.add_vertex(point(id));
    for (std::size_t f = 0; f < nf; ++f) {
      const auto& w = faces[f];
      kept[f] = probe.add_face(Mesh::VertexHandle(static_cast<int>(w[0])), Mesh::VertexHandle(static_cast<int>(w[1])),
                               Mesh::VertexHandle(static_cast<int>(w[2])))
                        .is_valid()
                    ? 1
                    : 0;
      if (!kept[f]) {
        if (first_refused < 0) first_refused = static_cast<std::int64_t>(f);
        ++refused;
      }
    }
  }
  if (refused > 0) {
    stats->warnings.push_back(name + ": " + plural(refused, "face", "faces") + " (the first is face " +
                              std::to_string(first_refused) +
                              " after the fix-ups) cannot join OpenMesh's halfedge mesh (a non-orientable "
                              "component); left out");
  }
  stats->dropped_faces = collapsed + duplicates + third + refused;

  // Pass 2: the kept faces on the vertices they use, numbered in id order.
  std::vector<std::uint32_t> index(nids, kNone);
  for (std::size_t f = 0; f < nf; ++f)
    if (kept[f])
      for (std::uint32_t v : faces[f]) index[v] = 0;
  std::uint32_t nused = 0;
  for (std::size_t id = 0; id < nids; ++id)
    if (index[id] == 0) index[id] = nused++;
  std::uint64_t reps = 0;
  for (std::size_t i = 0; i < nv; ++i) reps += rep[i] == i ? 1 : 0;
  stats->dropped_vertices = reps + (nids - nv) - nused;
  if (nused == 0) {
    return Error::make(ErrorCode::InvalidInput,
                       name + ": no face is left to subdivide (" + plural(in.triangles.size(), "triangle", "triangles") +
                           " read; every one collapsed when vertices at equal positions were welded, or cannot "
                           "join a manifold mesh)");
  }
  Mesh& m = out->mesh;
  m.reserve(nused, 3 * nf, nf);
  for (std::size_t id = 0; id < nids; ++id)
    if (index[id] != kNone) m.add_vertex(point(id));
  {
    std::lock_guard<std::mutex> lock(detail::openMeshMutex());
    detail::CaptureOpenMeshLog capture;
    for (std::size_t f = 0; f < nf; ++f) {
      if (!kept[f]) continue;
      const auto& w = faces[f];
      if (!m.add_face(Mesh::VertexHandle(static_cast<int>(index[w[0]])), Mesh::VertexHandle(static_cast<int>(index[w[1]])),
                      Mesh::VertexHandle(static_cast<int>(index[w[2]])))
               .is_valid()) {
        return Error::make(ErrorCode::Internal, name + ": OpenMesh refused face " + std::to_string(f) +
                                                    " on the second pass after accepting it on the first");
      }
    }
  }
  if (colors) {
    // A welded vertex's colour: the mean over the vertices welded into it; copies share it.
    std::vector<std::array<double, 4>> sum(nv, {0, 0, 0, 0});
    std::vector<std::uint32_t> count(nv, 0);
    for (std::size_t i = 0; i < nv; ++i) {
      for (int c = 0; c < 4; ++c) sum[rep[i]][c] += in.colors[i][c];
      ++count[rep[i]];
    }
    out->colors.resize(nused);
    for (std::size_t id = 0; id < nids; ++id) {
      if (index[id] == kNone) continue;
      const std::uint32_t r = source[id];
      for (int c = 0; c < 4; ++c)
        out->colors[index[id]][c] = static_cast<float>(sum[r][c] / static_cast<double>(count[r]));
    }
  }
  return Error::ok();
}

Error subdivideImpl(const std::string& name, const TriangleMesh& in, const SubdivideOptions& options,
                    TriangleMesh* out, SubdivideStats* stats, Progress* progress) {
  if (options.steps < -1 || options.steps > kMaxSteps) {
    return Error::make(ErrorCode::InvalidArgument, "subdivision steps " + std::to_string(options.steps) +
                                                       " outside 0.." + std::to_string(kMaxSteps));
  }
  if (options.steps < 0 && options.min_triangles == 0) {
    return Error::make(ErrorCode::InvalidArgument, "give a number of steps or a minimum triangle count");
  }
  stats->input_vertices = in.positions.size();
  stats->input_triangles = in.triangles.size();
  if (in.triangles.empty()) return Error::make(ErrorCode::InvalidInput, name + ": no triangles to subdivide");
  if (in.positions.size() > std::numeric_limits<std::int32_t>::max()) {
    return Error::make(ErrorCode::OverBudget, name + ": more vertices than OpenMesh can index");
  }
  if (!in.colors.empty() && in.colors.size() != in.positions.size()) {
    return Error::make(ErrorCode::InvalidInput, name + ": " + std::to_string(in.colors.size()) + " colours for " +
                                                    std::to_string(in.positions.size()) + " vertices");
  }
  for (std::size_t i = 0; i < in.positions.size(); ++i) {
    const auto& p = in.positions[i];
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
      return Error::make(ErrorCode::InvalidInput, name + ": vertex " + std::to_string(i) + " has a non-finite coordinate");
    }
  }
  for (std::size_t t = 0; t < in.triangles.size(); ++t) {
    for (std::uint32_t v : in.triangles[t]) {
      if (v >= in.positions.size()) {
        return Error::make(ErrorCode::InvalidInput, name + ": triangle " + std::to_string(t) + " has vertex index " +
                                                        std::to_string(v) + " >= " +
                                                        std::to_string(in.positions.size()) + " (the vertex count)");
      }
    }
  }

  Built built;
  if (Error e = build(name, in, &built, stats)) return e;
  Mesh& m = built.mesh;
  std::vector<std::array<float, 4>>& colors = built.colors;

  Counts counts{m.n_vertices(), m.n_edges(), m.n_faces()};
  stats->euler_characteristic =
      static_cast<int>(static_cast<std::int64_t>(counts.v) - static_cast<std::int64_t>(counts.e) +
                       static_cast<std::int64_t>(counts.f));
  std::uint64_t boundary = 0;
  for (const auto eh : m.edges())
    if (m.is_boundary(eh)) ++boundary;
  stats->boundary_edges = boundary;
  int max_valence = 0;
  for (const auto vh : m.vertices()) max_valence = std::max(max_valence, static_cast<int>(m.valence(vh)));
  stats->max_valence = max_valence;

  // The steps, and the budgets checked on the exact counts of each one before the first.
  int steps = options.steps;
  if (steps < 0) {
    steps = 0;
    for (std::uint64_t f = counts.f; f < options.min_triangles; f *= 4) {
      if (++steps > kMaxSteps || f > std::numeric_limits<std::uint64_t>::max() / 4) break;
    }
  }
  const bool colored = !colors.empty();
  Counts c = counts;
  std::uint64_t peak = estimateSubdivideBytes(c.v, c.e, c.f, 0, colored);
  int counted = 0;  // steps whose counts are known; fewer than `steps` when over already
  for (; counted < steps; ++counted) {
    // Over already (more steps only add), or past what the counts can hold without overflow.
    if (c.f > options.max_triangles || c.f > kCountLimit || counted >= kMaxSteps) break;
    const std::uint64_t e0 = c.e;
    c = c.next();
    peak = std::max(peak, estimateSubdivideBytes(c.v, c.e, c.f, e0, colored));
  }
  stats->estimated_peak_bytes = peak;
  if (counted < steps || c.f > options.max_triangles) {
    return Error::make(ErrorCode::OverBudget,
                       name + ": " + (steps > kMaxSteps ? "more than " + std::to_string(kMaxSteps) : std::to_string(steps)) +
                           " Loop steps on " + std::to_string(counts.f) + " triangles would give " +
                           (counted < steps ? "more than " : "") + std::to_string(c.f) +
                           " triangles, over the limit of " + std::to_string(options.max_triangles) +
                           " (--max-triangles)");
  }
  if (options.max_memory > 0 && peak > options.max_memory) {
    return Error::make(ErrorCode::OverBudget,
                       name + ": " + std::to_string(steps) + " Loop steps to " + std::to_string(c.f) +
                           " triangles need an estimated " + std::to_string(peak >> 20) + " MiB, over the limit of " +
                           std::to_string(options.max_memory >> 20) + " MiB (--max-memory)");
  }

  OpenMesh::Subdivider::Uniform::LoopT<Mesh> loop;
  // LoopT's weight table covers valences below 50 by default and indexes it unchecked; old
  // vertices keep their valence and new ones get 6 (4 on a boundary), so this covers every step.
  loop.init_weights(static_cast<std::size_t>(std::max(max_valence, 6)) + 1);
  if (!loop.attach(m)) return Error::make(ErrorCode::Internal, name + ": OpenMesh's Loop subdivider did not attach");
  // Detached on every way out: SubdividerT's destructor detaches through a virtual cleanup(),
  // which from the base destructor is pure ("pure virtual method called" on a cancelled or
  // failed step, seen under the Debug ASan build).
  struct Detach {
    OpenMesh::Subdivider::Uniform::LoopT<Mesh>* loop;
    ~Detach() {
      loop->detach();  // a no-op once detached
    }
  } detachGuard{&loop};
  std::vector<std::array<std::uint32_t, 2>> ends;
  if (colored) colors.reserve(c.v);  // the final count at once: no copy on growth past the model
  for (int s = 0; s < steps; ++s) {
    if (progress != nullptr && !progress->poll(static_cast<float>(s) / static_cast<float>(steps))) {
      return Error::make(ErrorCode::Cancelled, name + ": subdivision cancelled");
    }
    const Counts before{m.n_vertices(), m.n_edges(), m.n_faces()};
    const Counts after = before.next();
    m.reserve(after.v, after.e, after.f);  // once per step: no doubling growth past the model
    if (!colors.empty()) {
      ends.resize(before.e);
      for (const auto eh : m.edges()) {
        const auto h = m.halfedge_handle(eh, 0);
        ends[eh.idx()] = {static_cast<std::uint32_t>(m.from_vertex_handle(h).idx()),
                          static_cast<std::uint32_t>(m.to_vertex_handle(h).idx())};
      }
    }
    if (!loop(1)) return Error::make(ErrorCode::Internal, name + ": OpenMesh's Loop subdivision step failed");
    if (m.n_vertices() != after.v || m.n_edges() != after.e || m.n_faces() != after.f) {
      return Error::make(ErrorCode::Internal, name + ": Loop step " + std::to_string(s + 1) + " gave " +
                                                  std::to_string(m.n_faces()) + " faces, expected " +
                                                  std::to_string(after.f));
    }
    if (!colors.empty()) {
      // LoopT splits the edges in order: edge e's new vertex is vertex V + e, and the edge keeps
      // its first halfedge's origin and now ends there. Checked, since colours rely on it.
      colors.resize(after.v);
      for (std::uint64_t e = 0; e < before.e; ++e) {
        const auto h = m.halfedge_handle(Mesh::EdgeHandle(static_cast<int>(e)), 0);
        const std::uint64_t mid = before.v + e;
        if (static_cast<std::uint64_t>(m.to_vertex_handle(h).idx()) != mid ||
            static_cast<std::uint32_t>(m.from_vertex_handle(h).idx()) != ends[e][0]) {
          return Error::make(ErrorCode::Internal, name + ": OpenMesh's Loop step numbered its new vertices "
                                                         "otherwise than this build expects; colours cannot follow");
        }
        const auto& a = colors[ends[e][0]];
        const auto& b = colors[ends[e][1]];
        for (int k = 0; k < 4; ++k) colors[mid][k] = 0.5f * (a[k] + b[k]);
      }
    }
    stats->steps = s + 1;
  }
  loop.detach();
  ends = {};
  if (progress != nullptr && !progress->poll(1.0f)) return Error::make(ErrorCode::Cancelled, name + ": subdivision cancelled");

  TriangleMesh result;
  result.positions.resize(m.n_vertices());
  for (const auto vh : m.vertices()) {
    const Mesh::Point& p = m.point(vh);
    result.positions[static_cast<std::size_t>(vh.idx())] = {p[0], p[1], p[2]};
  }
  result.triangles.reserve(m.n_faces());
  for (const auto fh : m.faces()) {
    std::array<std::uint32_t, 3> t{};
    int k = 0;
    for (const auto vh : m.fv_range(fh)) {
      if (k == 3) return Error::make(ErrorCode::Internal, name + ": a subdivided face is not a triangle");
      t[static_cast<std::size_t>(k++)] = static_cast<std::uint32_t>(vh.idx());
    }
    if (k != 3) return Error::make(ErrorCode::Internal, name + ": a subdivided face is not a triangle");
    result.triangles.push_back(t);
  }
  m.clear();
  result.colors = std::move(colors);
  *out = std::move(result);
  return Error::ok();
}

}  // namespace

std::uint64_t estimateSubdivideBytes(std::uint64_t v, std::uint64_t e, std::uint64_t f, std::uint64_t e0,
                                     bool colors) {
  // The step's peak is where reserve() reallocates LoopT's edge points: the old array still held.
  const std::uint64_t step = 28 * v + 44 * e + 4 * f + 12 * e0 + (colors ? 16 * v + 8 * e0 : 0);
  const std::uint64_t output = 28 * v + 32 * e + 16 * f + (colors ? 16 * v : 0);
  const std::uint64_t ply = 24 * v + 25 * f + (colors ? 19 * v : 0);
  return std::max({step, output, ply});
}

TriangleMesh flattenScene(const Scene& scene, std::vector<std::string>* warnings) {
  TriangleMesh out;
  bool colored = false;
  for (const MeshPart& part : scene.parts) {
    if (!part.colors.empty()) colored = true;
    if (part.material >= 0) {
      const Material& mat = scene.materials[static_cast<std::size_t>(part.material)];
      if (mat.base_color[0] != 1.0f || mat.base_color[1] != 1.0f || mat.base_color[2] != 1.0f) colored = true;
      if (mat.texture >= 0 && warnings != nullptr) {
        warnings->push_back(part.name + ": texture '" +
                            scene.textures[static_cast<std::size_t>(mat.texture)].name +
                            "' is not carried over (the output has vertex colours at most)");
      }
    }
  }
  for (const MeshPart& part : scene.parts) {
    const auto base = static_cast<std::uint32_t>(out.positions.size());
    out.positions.insert(out.positions.end(), part.positions.begin(), part.positions.end());
    if (colored) {
      std::array<float, 4> factor{1, 1, 1, 1};
      if (part.material >= 0) factor = scene.materials[static_cast<std::size_t>(part.material)].base_color;
      for (std::size_t i = 0; i < part.positions.size(); ++i) {
        std::array<float, 4> c = part.colors.empty() ? std::array<float, 4>{1, 1, 1, 1} : part.colors[i];
        for (int k = 0; k < 4; ++k) c[k] *= factor[k];
        out.colors.push_back(c);
      }
    }
    for (const auto& t : part.triangles) out.triangles.push_back({base + t[0], base + t[1], base + t[2]});
  }
  return out;
}

Error subdivideLoop(const std::string& name, const TriangleMesh& in, const SubdivideOptions& options,
                    TriangleMesh* out, SubdivideStats* stats, Progress* progress) {
  if (out == nullptr || stats == nullptr) return Error::make(ErrorCode::InvalidArgument, "subdivideLoop: out or stats is null");
  *out = TriangleMesh{};
  *stats = SubdivideStats{};
  if (progress != nullptr) progress->start("subdivide");
  Error err;
  try {
    err = subdivideImpl(name, in, options, out, stats, progress);
  } catch (const std::bad_alloc&) {
    err = Error::make(ErrorCode::OverBudget, name + ": out of memory while subdividing");
  } catch (const std::exception& e) {
    err = Error::make(ErrorCode::Internal, name + ": " + printable(e.what(), 200));
  }
  if (err) *out = TriangleMesh{};
  if (progress != nullptr) progress->end();
  return err;
}

Error writeMeshPly(const TriangleMesh& mesh, const std::string& path, const std::string& comment) {
  if (mesh.positions.size() > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max())) {
    return Error::make(ErrorCode::InvalidArgument, path + ": more vertices than PLY int indices can address");
  }
  if (comment.find_first_of("\r\n") != std::string::npos) {
    return Error::make(ErrorCode::InvalidArgument, path + ": the PLY comment must be one line");
  }
  const bool colors = !mesh.colors.empty();
  if (colors && mesh.colors.size() != mesh.positions.size()) {
    return Error::make(ErrorCode::InvalidArgument, path + ": colour and position counts differ");
  }
  std::string head = "ply\nformat binary_little_endian 1.0\n";
  if (!comment.empty()) head += "comment " + comment + "\n";
  head += "element vertex " + std::to_string(mesh.positions.size()) +
          "\nproperty float x\nproperty float y\nproperty float z\n";
  if (colors) head += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  head += "element face " + std::to_string(mesh.triangles.size()) +
          "\nproperty list uchar int vertex_indices\nend_header\n";
  const std::size_t vbytes = colors ? 15 : 12;
  std::vector<std::uint8_t> bytes(head.size() + vbytes * mesh.positions.size() + 13 * mesh.triangles.size());
  std::memcpy(bytes.data(), head.data(), head.size());
  std::uint8_t* p = bytes.data() + head.size();
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    std::memcpy(p, mesh.positions[i].data(), 12);  // the project only targets little-endian hosts
    if (colors)
      for (int k = 0; k < 3; ++k) p[12 + k] = geom::linearToSrgb8(mesh.colors[i][static_cast<std::size_t>(k)]);
    p += vbytes;
  }
  for (const auto& t : mesh.triangles) {
    for (std::uint32_t v : t) {
      if (v >= mesh.positions.size()) {
        return Error::make(ErrorCode::InvalidArgument, path + ": a triangle index is >= the vertex count");
      }
    }
    p[0] = 3;
    const std::int32_t idx[3] = {static_cast<std::int32_t>(t[0]), static_cast<std::int32_t>(t[1]),
                                 static_cast<std::int32_t>(t[2])};
    std::memcpy(p + 1, idx, 12);
    p += 13;
  }
  if (format::Error e = format::writeFileAtomic(path, bytes.data(), bytes.size())) {
    return Error::make(ErrorCode::IoError, e.message.find(path) == std::string::npos ? path + ": " + e.message : e.message);
  }
  return Error::ok();
}

}  // namespace svo::bake
