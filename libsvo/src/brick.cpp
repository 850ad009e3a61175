// The bricked bake: plan, one brick, merge, brick files. The contract is in svo/bake/brick.h.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cerrno>
#include <cstring>
#include <functional>
#include <string>
#include <type_traits>

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <tbb/info.h>
#include <tbb/task_arena.h>

#include "svo/bake/brick.h"
#include "svo/format/slab.h"

namespace svo::bake {
namespace {

double seconds(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

std::uint32_t levelOf(std::uint32_t resolution) {
  std::uint32_t n = 0;
  while ((1u << n) < resolution) ++n;
  return n;
}

int arenaThreads(unsigned threads) {
  return threads > 0 ? std::min(static_cast<int>(threads), tbb::info::default_concurrency())
                     : tbb::task_arena::automatic;
}

// The scene's share of planBake's peak model (what every brick job holds whatever its brick).
std::uint64_t sceneShare(const BakePlan& p) {
  return p.estimated_peak_bytes - kPeakBytesPerVoxel * p.estimated_voxels - kPeakBytesFixed;
}

}  // namespace

std::uint64_t fnv1a64(const void* data, std::size_t size, std::uint64_t h) {
  const auto* p = static_cast<const std::uint8_t*>(data);
  for (std::size_t i = 0; i < size; ++i) {
    h ^= p[i];
    h *= 0x100000001b3ull;
  }
  return h;
}

std::uint64_t brickPairLimit(const BakePlan& whole) {
  // The pass keeps sums per brick, not a list of pairs, so the limit is no longer the plan's
  // memory (it was a quarter of --max-memory at 16 bytes a pair, which refused a 50M-triangle
  // mesh under 1G at any level): it bounds the triangle files (about 100 bytes a pair) and the
  // bricks' repeated work at 16 bricks per triangle on average, at least 2^24 pairs.
  return std::max<std::uint64_t>(std::uint64_t{1} << 24, 16 * whole.triangles);
}

Error planBricks(const BakeOptions& options, const Scene& scene, std::uint32_t level, BrickPlan* out) {
  BakeOptions o = options;
  o.max_memory = 0;
  BrickPlan plan;
  if (Error e = planBake(o, scene, &plan.bake)) {
    *out = plan;
    return e;
  }
  const GridSpec& grid = plan.bake.grid;
  const std::uint32_t n = levelOf(grid.resolution);
  if (level > n || level > kMaxBrickLevel) {
    return Error::make(ErrorCode::InvalidArgument,
                       "brick level " + std::to_string(level) + " is not in [0, " +
                           std::to_string(std::min(n, kMaxBrickLevel)) + "] for resolution " +
                           std::to_string(grid.resolution));
  }
  // The first pass (BrickPass): each non-degenerate triangle's reach in bricks.
  BrickPass pass(plan.bake, level, brickPairLimit(plan.bake), brickMemory(scene, plan.bake, options.max_memory));
  std::vector<std::uint64_t> codes;
  bool degenerate = false;
  for (const MeshPart& part : scene.parts) {
    const std::size_t nv = part.positions.size();
    for (const auto& t : part.triangles) {
      if (t[0] >= nv || t[1] >= nv || t[2] >= nv) {
        return Error::make(ErrorCode::InvalidInput,
                           (part.name.empty() ? std::string("a part") : part.name) + ": a triangle index is out of range");
      }
      if (Error e = pass.add(part.positions[t[0]], part.positions[t[1]], part.positions[t[2]], &codes, &degenerate)) {
        if (e.code == ErrorCode::InvalidInput) e.message = (part.name.empty() ? std::string("a part") : part.name) + ": " + e.message;
        return e;
      }
    }
  }
  pass.finish(&plan);
  *out = std::move(plan);
  return Error::ok();
}

BrickPass::BrickPass(const BakePlan& bake, std::uint32_t level, std::uint64_t max_pairs, const BrickMemory& memory)
    : bake_(bake), memory_(memory), level_(level), shift_(levelOf(bake.grid.resolution) - level), max_pairs_(max_pairs) {}

std::size_t brickTriangleBufferBytes(std::uint64_t max_memory) {
  const std::uint64_t b = max_memory > 0 ? max_memory / 64 : std::uint64_t{64} << 20;
  return static_cast<std::size_t>(std::clamp<std::uint64_t>(b, std::uint64_t{1} << 20, std::uint64_t{64} << 20));
}

BrickMemory brickMemory(const Scene& scene, const BakePlan& whole, std::uint64_t max_memory) {
  BrickMemory m;
  m.plan_bytes = sceneShare(whole);
  for (const Texture& t : scene.textures) m.shared_bytes += t.rgba.size();
  for (const MeshPart& p : scene.parts) {
    if (p.triangles.empty()) continue;
    // loadBrickScene's arrays: three unshared vertices and a triangle; the triangle file's record
    // (index, part, the same values) is freed before the voxelizer makes its grid-space copy
    // (3 double xyz, 20 bytes of triangle), so only the larger of the two counts.
    const std::uint64_t attrs = 36 + (p.normals.empty() ? 0 : 36) + (p.colors.empty() ? 0 : 48) + (p.uvs.empty() ? 0 : 24);
    const std::uint64_t record = 12 + attrs;
    m.record_bytes = std::max(m.record_bytes, record);
    m.bytes_per_triangle = std::max(m.bytes_per_triangle, attrs + 12 + std::max<std::uint64_t>(record, 72 + 20));
  }
  m.buffer_bytes = brickTriangleBufferBytes(max_memory);
  return m;
}

Error BrickPass::add(const std::array<float, 3>& pa, const std::array<float, 3>& pb, const std::array<float, 3>& pc,
                     std::vector<std::uint64_t>* codes, bool* degenerate) {
  codes->clear();
  *degenerate = false;
  const GridSpec& grid = bake_.grid;
  const std::int64_t res = grid.resolution;
  const double h = grid.voxel_size;
  const std::array<float, 3>* p[3] = {&pa, &pb, &pc};
  geom::Vec3d g[3];
  for (int v = 0; v < 3; ++v)
    for (int a = 0; a < 3; ++a) g[v][a] = (static_cast<double>((*p[v])[a]) - grid.origin[a]) / h;
  const double ux = g[1][0] - g[0][0], uy = g[1][1] - g[0][1], uz = g[1][2] - g[0][2];
  const double vx = g[2][0] - g[0][0], vy = g[2][1] - g[0][1], vz = g[2][2] - g[0][2];
  const double cx = uy * vz - uz * vy, cy = uz * vx - ux * vz, cz = ux * vy - uy * vx;
  const double area2 = cx * cx + cy * cy + cz * cz;
  if (!(area2 > 0)) {  // degenerate: turns nothing on (the voxelizer's test, bit for bit)
    *degenerate = true;
    ++degenerate_;
    return Error::ok();
  }
  if (!std::isfinite(area2)) return Error::make(ErrorCode::InvalidInput, "a vertex is not finite");
  ++kept_;
  // The reach: the bounding box grown by one cell, which holds every cell the voxelizer's overlap
  // range and OpenVDB distance band can touch.
  std::int64_t blo[3], bhi[3];
  for (int a = 0; a < 3; ++a) {
    const double mn = std::min(g[0][a], std::min(g[1][a], g[2][a])) - 1.0 - kOverlapEpsilon;
    const double mx = std::max(g[0][a], std::max(g[1][a], g[2][a])) + 1.0 + kOverlapEpsilon;
    const std::int64_t lo = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::floor(mn)));
    const std::int64_t hi = std::min<std::int64_t>(res - 1, static_cast<std::int64_t>(std::floor(mx)));
    if (lo > hi) return Error::ok();
    blo[a] = lo >> shift_;
    bhi[a] = hi >> shift_;
  }
  // A triangle's bounding box in bricks can hold far more bricks than it touches (a large
  // diagonal triangle over fine bricks): refuse a plan whose list would not fit.
  const double pairs = static_cast<double>(bhi[0] - blo[0] + 1) * static_cast<double>(bhi[1] - blo[1] + 1) *
                       static_cast<double>(bhi[2] - blo[2] + 1);
  if (static_cast<double>(pairs_) + pairs > static_cast<double>(max_pairs_)) {
    return Error::make(ErrorCode::OverBudget,
                       "brick level " + std::to_string(level_) + " needs more than " + std::to_string(max_pairs_) +
                           " (triangle, brick) pairs in the plan; choose a coarser brick level");
  }
  pairs_ += static_cast<std::uint64_t>(pairs);
  const double area = 0.5 * std::sqrt(area2);  // grid units (cells^2)
  for (std::int64_t z = blo[2]; z <= bhi[2]; ++z)
    for (std::int64_t y = blo[1]; y <= bhi[1]; ++y)
      for (std::int64_t x = blo[0]; x <= bhi[0]; ++x)
        codes->push_back(geom::mortonEncode(static_cast<std::uint32_t>(x), static_cast<std::uint32_t>(y),
                                            static_cast<std::uint32_t>(z)));
  std::sort(codes->begin(), codes->end());
  for (const std::uint64_t c : *codes) {
    Acc& acc = bricks_[c];
    ++acc.triangles;
    acc.area += area;
  }
  return Error::ok();
}

void BrickPass::finish(BrickPlan* out) const {
  BrickPlan plan;
  plan.bake = bake_;
  plan.level = level_;
  std::vector<std::uint64_t> codes;
  codes.reserve(bricks_.size());
  for (const auto& b : bricks_) codes.push_back(b.first);
  std::sort(codes.begin(), codes.end());
  const double brickCells = std::pow(static_cast<double>(std::uint64_t{1} << shift_), 3.0);
  std::uint64_t largest = 0, largestBrick = 0, pairs = 0;
  for (const std::uint64_t c : codes) {
    const Acc& acc = bricks_.at(c);
    const double count = static_cast<double>(acc.triangles);
    // As estimateLeafVoxels, over the triangles reaching the brick (a triangle over several
    // bricks counts in each: an over-estimate at the brick faces).
    double est = std::min(std::max(1.5 * acc.area, count), brickCells);
    est = std::min(est, static_cast<double>(bake_.estimated_voxels));
    plan.codes.push_back(c);
    plan.triangles.push_back(acc.triangles);
    plan.estimated_voxels.push_back(static_cast<std::uint64_t>(std::ceil(est)));
    largest = std::max(largest, plan.estimated_voxels.back());
    // A brick holds its own triangles (its Scene from its triangle file) and its voxels.
    largestBrick = std::max(largestBrick, memory_.bytes_per_triangle * acc.triangles +
                                              kPeakBytesPerVoxel * plan.estimated_voxels.back());
    pairs += acc.triangles;
  }
  const std::uint64_t perBricks = kMergeBytesPerBrick * plan.codes.size();
  plan.estimated_brick_peak_bytes = kPeakBytesFixed + memory_.shared_bytes + largestBrick;
  plan.estimated_merge_peak_bytes = kPeakBytesFixed + kMergeBytesFixed + perBricks + kMergeBytesPerVoxel * largest;
  // The plan: its input, the writer's buffer (records and one (brick, offset) pair per brick a
  // triangle reaches, never more than all of them) and this pass's per-brick sums.
  const std::uint64_t records = memory_.record_bytes * bake_.triangles + 16 * pairs;
  plan.estimated_plan_peak_bytes = kPeakBytesFixed + memory_.plan_bytes +
                                   std::min<std::uint64_t>(memory_.buffer_bytes, records) + 64 * plan.codes.size();
  // In one process the three phases follow one another (the input is freed once the triangle
  // files are written); the merge's per-brick index grows while the bricks are baked.
  plan.estimated_peak_bytes = std::max({plan.estimated_plan_peak_bytes, plan.estimated_brick_peak_bytes + perBricks,
                                        plan.estimated_merge_peak_bytes});
  *out = std::move(plan);
}

Error chooseBrickLevel(const BakeOptions& options, const Scene& scene, std::uint64_t max_memory, BrickPlan* out) {
  BakeOptions o = options;
  o.max_memory = 0;
  BakePlan whole;
  if (Error e = planBake(o, scene, &whole)) return e;
  return chooseBrickLevelWith(
      whole, max_memory, brickMemory(scene, whole, options.max_memory),
      [&](std::uint32_t level, BrickPlan* plan) { return planBricks(options, scene, level, plan); }, out);
}

Error chooseBrickLevelWith(const BakePlan& whole, std::uint64_t max_memory, const BrickMemory& memory,
                           const std::function<Error(std::uint32_t, BrickPlan*)>& plan_level, BrickPlan* out) {
  // Whatever the level, the plan's input (or the bricks' shared part) and the fixed costs stay:
  // when they alone exceed the limit, refuse at once instead of planning every level.
  const std::uint64_t base = std::max(memory.plan_bytes, memory.shared_bytes) + kPeakBytesFixed + kMergeBytesFixed;
  const auto refuse = [&](std::uint64_t est, std::uint32_t level) {
    return Error::make(ErrorCode::OverBudget,
                       "estimated peak memory " + std::to_string(est) + " bytes even in bricks of level " +
                           std::to_string(level) + " at resolution " + std::to_string(whole.grid.resolution) +
                           " exceeds the limit of " + std::to_string(max_memory) +
                           " bytes (the input or the bricks' shared part and the fixed costs alone need " +
                           std::to_string(base) + ")");
  };
  // Bricks of at least kMinBrickCells cells per side: finer ones save little (the voxelizer's
  // own work bricks are 16^3) and each brick reads the whole scene again.
  const std::uint32_t n = levelOf(whole.grid.resolution);
  const std::uint32_t top = std::max(std::min(n, 1u), std::min(n > kMinBrickBits ? n - kMinBrickBits : 0u, kMaxBrickLevel));
  if (base > max_memory) return refuse(base, top);
  BrickPlan plan;
  for (std::uint32_t level = 1; level <= top; ++level) {
    BrickPlan next;
    if (Error e = plan_level(level, &next)) {
      if (e.code == ErrorCode::OverBudget && level > 1) return refuse(plan.estimated_peak_bytes, level - 1);
      return e;
    }
    plan = std::move(next);
    if (plan.estimated_peak_bytes <= max_memory) {
      *out = std::move(plan);
      return Error::ok();
    }
  }
  const std::uint64_t est = top >= 1 ? plan.estimated_peak_bytes : whole.estimated_peak_bytes;
  *out = std::move(plan);
  return refuse(est, top);
}

Error bakeBrick(const BakeOptions& options, const Scene& scene, const GridSpec& grid, std::uint32_t level,
                std::uint64_t code, BrickResult* out, Progress* progress) {
  *out = BrickResult{};
  const std::uint32_t n = levelOf(grid.resolution);
  if (level > n || code >= (std::uint64_t{1} << (3 * level))) {
    return Error::make(ErrorCode::InvalidArgument,
                       "brick " + std::to_string(code) + " of level " + std::to_string(level) + " is not in the grid");
  }
  BrickResult r;
  r.resolution = grid.resolution;
  r.level = level;
  r.code = code;
  Error err;
  tbb::task_arena arena(arenaThreads(options.threads));
  arena.execute([&] {
    using clock = std::chrono::steady_clock;
    const auto t0 = clock::now();
    std::uint32_t b[3];
    geom::mortonDecode(code, &b[0], &b[1], &b[2]);
    const std::uint32_t size = grid.resolution >> level;
    VoxelizeOptions vo;
    vo.progress = progress;
    vo.mesh_to_volume = std::getenv("SVO_BAKE_MESH_TO_VOLUME") != nullptr;
    vo.region = true;
    for (int a = 0; a < 3; ++a) {
      vo.region_lo[a] = b[a] * size;
      vo.region_hi[a] = b[a] * size + size - 1;
    }
    std::vector<Leaf> leaves;
    err = voxelize(scene, grid, vo, &leaves, &r.voxelize);
    const auto t1 = clock::now();
    r.seconds_voxelize = seconds(t0, t1);
    if (err || leaves.empty()) return;
    r.leaf_voxels = leaves.size();
    format::Tree t;
    LevelCodes codes;
    std::vector<LevelNormalStats> normalStats;
    std::vector<Leaf> top;
    err = buildLevels(std::move(leaves), grid.resolution, &t, &codes, progress, &normalStats, level, &top);
    const auto t2 = clock::now();
    r.seconds_levels = seconds(t1, t2);
    if (err) return;
    if (top.size() != 1 || top[0].morton != code) {
      err = Error::make(ErrorCode::Internal, "brick " + std::to_string(code) + ": its leaves do not make one subtree");
      return;
    }
    // No fade directions: the format derives them from the masks (bake.cpp).
    ShapeStats shape;
    if (options.shape == BakeOptions::Shape::Slab) {
      err = computeShapes(scene, grid, codes, &t, &shape, progress, vo.region_lo.data(), vo.region_hi.data());
      r.seconds_shape = seconds(t2, clock::now());
      if (err) return;
      r.shape_pairs = shape.pairs;
    }
    r.root = top[0];
    for (std::uint32_t l = level; l <= n; ++l) {
      LevelCount c;
      c.nodes = t.levels[l].nodeCount();
      c.redundant = l < n ? 8 * c.nodes - t.levels[l + 1].nodeCount() : 0;
      c.normal_disagreements = normalStats[l].disagreeing;
      c.normal_clustered = normalStats[l].clustered;
      if (options.shape == BakeOptions::Shape::Slab) {
        c.shape_full = shape.full[l];
        c.shape_half_codes = shape.half_codes[l];
      }
      r.counts.push_back(c);
      r.levels.push_back(std::move(t.levels[l]));
    }
  });
  if (err) return err;
  *out = std::move(r);
  return Error::ok();
}

namespace {

// A brick's counters into the merge's (BrickMerger::add, StreamingMerge::add).
void addBrickStats(const BrickResult& brick, BakeStats* stats) {
  VoxelizeStats& v = stats->voxelize;
  v.candidates += brick.voxelize.candidates;
  v.confirmed_fast += brick.voxelize.confirmed_fast;
  v.confirmed_search += brick.voxelize.confirmed_search;
  v.rejected += brick.voxelize.rejected;
  v.closest_fallbacks += brick.voxelize.closest_fallbacks;
  // Every brick reads the whole scene: each counts all of its degenerate triangles.
  v.degenerate_triangles = brick.voxelize.degenerate_triangles;
  v.seconds_surface += brick.voxelize.seconds_surface;
  v.cpu_seconds_surface += brick.voxelize.cpu_seconds_surface;
  v.seconds_attributes += brick.voxelize.seconds_attributes;
  stats->seconds_voxelize += brick.seconds_voxelize;
  stats->seconds_levels += brick.seconds_levels;
  stats->seconds_redundant += brick.seconds_redundant;
  stats->seconds_shape += brick.seconds_shape;
  for (std::size_t i = 0; i < brick.counts.size(); ++i) {
    LevelCount& c = stats->levels[brick.level + i];
    const LevelCount& b = brick.counts[i];
    c.nodes += b.nodes;
    c.redundant += b.redundant;
    c.shape_full += b.shape_full;
    for (int k = 0; k < 8; ++k) c.shape_half_codes[k] += b.shape_half_codes[k];
    c.normal_disagreements += b.normal_disagreements;
    c.normal_clustered += b.normal_clustered;
  }
  stats->leaf_voxels += brick.leaf_voxels;
  stats->shape_pairs += brick.shape_pairs;
}

// The levels above B of *t, whose level B holds the bricks' roots (their normals and, for
// slabs, slabs) and whose deeper levels may be empty: built from `roots` in full precision, their
// slabs, the tree's header fields; stats gets those levels' counts, the
// totals and the warnings (BrickMerger::finish, StreamingMerge::write).
Error finishUpperLevels(const MergeSpec& spec, std::uint32_t finest, std::vector<Leaf> roots, format::Tree* t,
                        BakeStats* stats, Progress* progress) {
  LevelCodes codes(finest + 1);
  std::vector<LevelNormalStats> normalStats(finest + 1);
  const auto t0 = std::chrono::steady_clock::now();
  if (Error e = buildUpperLevels(std::move(roots), spec.level, t, &codes, progress, &normalStats)) return e;
  const auto t1 = std::chrono::steady_clock::now();  // no fade directions to compute (bake.cpp)
  if (spec.shape == BakeOptions::Shape::Slab) {
    ShapeStats shape;
    shape.full.assign(finest + 1, 0);
    shape.half_codes.assign(finest + 1, {});
    if (Error e = computeParentShapes(codes, t, spec.level, &shape, progress)) return e;
    for (std::uint32_t l = 0; l < spec.level; ++l) {
      stats->levels[l].shape_full = shape.full[l];
      stats->levels[l].shape_half_codes = shape.half_codes[l];
    }
  }
  stats->seconds_levels += seconds(t0, t1);
  stats->seconds_shape += seconds(t1, std::chrono::steady_clock::now());
  for (int a = 0; a < 3; ++a) {
    t->bounds_min[a] = spec.bounds_min[a];
    t->bounds_max[a] = spec.bounds_max[a];
    t->grid_origin[a] = spec.grid.origin[a];
  }
  t->voxel_size = spec.grid.voxel_size;
  t->flags = format::kFlagNone;
  t->metadata = spec.metadata;
  stats->total_nodes = 0;
  stats->total_redundant = 0;
  for (std::uint32_t l = 0; l <= finest; ++l) {
    LevelCount& c = stats->levels[l];
    if (l < spec.level) {
      c.nodes = t->levels[l].nodeCount();
      c.redundant = 8 * c.nodes - t->levels[l + 1].nodeCount();  // level B holds the bricks' roots
      c.normal_disagreements = normalStats[l].disagreeing;
      c.normal_clustered = normalStats[l].clustered;
    }
    stats->total_nodes += c.nodes;
    stats->total_redundant += c.redundant;
  }
  if (stats->voxelize.degenerate_triangles > 0) {
    stats->warnings.push_back(std::to_string(stats->voxelize.degenerate_triangles) +
                              " degenerate (zero-area) triangles skipped by the voxelizer");
    if (progress) progress->warn(stats->warnings.back());
  }
  return Error::ok();
}

std::vector<std::uint64_t> levelCounts(const format::Tree& t) {
  std::vector<std::uint64_t> counts;
  for (const format::LevelData& d : t.levels) counts.push_back(d.nodeCount());
  return counts;
}

}  // namespace

Error checkMergeCounts(const std::vector<std::uint64_t>& nodes) {
  const std::string limit = format::nodeLimitError(nodes);
  return limit.empty() ? Error::ok() : Error::make(ErrorCode::OverBudget, limit);
}

BrickMerger::BrickMerger(const MergeSpec& spec) : spec_(spec) {
  finest_ = levelOf(spec.grid.resolution);
  tree_.resolution = spec.grid.resolution;
  tree_.levels.assign(finest_ + 1, format::LevelData{});
  stats_.levels.assign(finest_ + 1, LevelCount{});
}

Error BrickMerger::add(BrickResult&& brick) {
  if (brick.resolution != spec_.grid.resolution || brick.level != spec_.level) {
    return Error::make(ErrorCode::InvalidArgument, "brick " + std::to_string(brick.code) +
                                                       " is of another grid or brick level");
  }
  if (haveLast_ && brick.code <= last_) {
    return Error::make(ErrorCode::InvalidArgument,
                       "brick " + std::to_string(brick.code) + " comes after brick " + std::to_string(last_));
  }
  haveLast_ = true;
  last_ = brick.code;
  const bool slabs = spec_.shape == BakeOptions::Shape::Slab;
  if (!brick.empty() &&
      (brick.levels.size() != finest_ - spec_.level + 1 || brick.counts.size() != brick.levels.size() ||
       brick.levels[0].nodeCount() != 1 || brick.root.morton != brick.code ||
       (!brick.levels[0].slabs.empty()) != slabs)) {
    return Error::make(ErrorCode::InvalidArgument, "brick " + std::to_string(brick.code) +
                                                       " does not match the merge (levels, root or shape)");
  }
  addBrickStats(brick, &stats_);
  if (brick.empty()) return Error::ok();
  auto append = [](auto& dst, auto& src) {
    dst.insert(dst.end(), src.begin(), src.end());
    std::decay_t<decltype(src)>().swap(src);
  };
  for (std::size_t i = 0; i < brick.levels.size(); ++i) {
    format::LevelData& d = tree_.levels[spec_.level + i];
    format::LevelData& s = brick.levels[i];
    append(d.masks, s.masks);
    append(d.colors, s.colors);
    append(d.normals, s.normals);
    append(d.slabs, s.slabs);
  }
  roots_.push_back(brick.root);
  brick = BrickResult{};
  return Error::ok();
}

Error BrickMerger::finish(format::Tree* tree, BakeStats* statsOut, Progress* progress) {
  *tree = format::Tree{};
  if (roots_.empty()) return Error::make(ErrorCode::InvalidInput, "no brick has a leaf voxel");
  for (std::size_t l = spec_.level; l <= finest_; ++l) {
    if (tree_.levels[l].nodeCount() > spec_.max_nodes_per_level) {
      return Error::make(ErrorCode::OverBudget, "level " + std::to_string(l) + " has " +
                                                    std::to_string(tree_.levels[l].nodeCount()) +
                                                    " nodes, more than the format's " +
                                                    std::to_string(spec_.max_nodes_per_level));
    }
  }
  if (Error e = checkMergeCounts(levelCounts(tree_))) return e;  // levels B..N (those above are empty)
  format::Tree t = std::move(tree_);
  tree_ = format::Tree{};
  if (Error e = finishUpperLevels(spec_, finest_, std::move(roots_), &t, &stats_, progress)) return e;
  if (Error e = checkMergeCounts(levelCounts(t))) return e;
  if (format::Error fe = format::checkTree(t)) {
    return Error::make(ErrorCode::Internal, "merged tree fails the format's check: " + fe.message);
  }
  *tree = std::move(t);
  if (statsOut) *statsOut = std::move(stats_);
  return Error::ok();
}

MergeSpec mergeSpecFor(const BakeOptions& options, const BrickPlan& plan, const std::array<float, 3>& bounds_min,
                       const std::array<float, 3>& bounds_max) {
  MergeSpec spec;
  spec.grid = plan.bake.grid;
  spec.level = plan.level;
  spec.bounds_min = bounds_min;
  spec.bounds_max = bounds_max;
  spec.shape = options.shape;
  spec.metadata = options.metadata;
  return spec;
}

Error bakeBricked(const BakeOptions& options, const Scene& scene, const BrickPlan& plan, format::Tree* tree,
                  BakeStats* stats, Progress* progress) {
  *tree = format::Tree{};
  BrickMerger merger(mergeSpecFor(options, plan, scene.bounds_min, scene.bounds_max));
  for (std::size_t i = 0; i < plan.codes.size(); ++i) {
    if (progress && !progress->poll(0.0f)) return Error::make(ErrorCode::Cancelled, "bake cancelled");
    BrickResult r;
    if (Error e = bakeBrick(options, scene, plan.bake.grid, plan.level, plan.codes[i], &r, progress)) {
      if (e.code != ErrorCode::Cancelled) {
        e.message = "brick " + std::to_string(i) + " of " + std::to_string(plan.codes.size()) + ": " + e.message;
      }
      return e;
    }
    if (Error e = merger.add(std::move(r))) return e;
  }
  BakeStats s;
  if (Error e = merger.finish(tree, &s, progress)) return e;
  s.plan = plan.bake;
  if (stats) *stats = std::move(s);
  return Error::ok();
}

// ---- Brick files --------------------------------------------------------------------------------
namespace {

constexpr char kBrickMagic[8] = {'\x89', 'S', 'V', 'O', 'B', 'R', 'K', '\n'};
// Version 2: no fade values (format 1.2 derives them from the masks); version 1 had one byte per
// redundant slot after the slabs.
constexpr std::uint32_t kBrickVersion = 2;

struct Writer {
  std::vector<std::uint8_t>* out;
  void bytes(const void* p, std::size_t n) {
    const auto* b = static_cast<const std::uint8_t*>(p);
    out->insert(out->end(), b, b + n);
  }
  void u32(std::uint32_t v) {
    for (int i = 0; i < 4; ++i) out->push_back(static_cast<std::uint8_t>(v >> (8 * i)));
  }
  void u64(std::uint64_t v) {
    for (int i = 0; i < 8; ++i) out->push_back(static_cast<std::uint8_t>(v >> (8 * i)));
  }
  void f32(float f) {
    std::uint32_t v;
    std::memcpy(&v, &f, 4);
    u32(v);
  }
  void f64(double d) {
    std::uint64_t v;
    std::memcpy(&v, &d, 8);
    u64(v);
  }
};

struct Reader {
  const std::uint8_t* p;
  std::size_t left;
  bool ok = true;
  bool take(void* dst, std::size_t n) {
    if (!ok || n > left) return ok = false;
    std::memcpy(dst, p, n);
    p += n;
    left -= n;
    return true;
  }
  std::uint32_t u32() {
    std::uint8_t b[4] = {};
    take(b, 4);
    std::uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= std::uint32_t{b[i]} << (8 * i);
    return v;
  }
  std::uint64_t u64() {
    std::uint8_t b[8] = {};
    take(b, 8);
    std::uint64_t v = 0;
    for (int i = 0; i < 8; ++i) v |= std::uint64_t{b[i]} << (8 * i);
    return v;
  }
  float f32() {
    const std::uint32_t v = u32();
    float f;
    std::memcpy(&f, &v, 4);
    return f;
  }
  double f64() {
    const std::uint64_t v = u64();
    double d;
    std::memcpy(&d, &v, 8);
    return d;
  }
};

}  // namespace

Error serializeBrick(const BrickResult& b, std::uint64_t key, std::uint32_t index, std::vector<std::uint8_t>* out) {
  out->clear();
  Writer w{out};
  w.bytes(kBrickMagic, 8);
  w.u32(kBrickVersion);
  w.u32(index);
  w.u64(key);
  w.u32(b.resolution);
  w.u32(b.level);
  w.u64(b.code);
  const bool slabs = !b.empty() && !b.levels[0].slabs.empty();
  w.u32(b.empty() ? 0u : static_cast<std::uint32_t>(b.levels.size()));
  w.u32(slabs ? 1u : 0u);
  for (int k = 0; k < 3; ++k) w.f32(b.root.color[k]);
  for (int k = 0; k < 3; ++k) w.f32(b.root.normal[k]);
  w.u64(b.leaf_voxels);
  w.u64(b.shape_pairs);
  w.u64(b.voxelize.candidates);
  w.u64(b.voxelize.confirmed_search);
  w.u64(b.voxelize.rejected);
  w.u64(b.voxelize.closest_fallbacks);
  w.u64(b.voxelize.degenerate_triangles);
  w.f64(b.seconds_voxelize);
  w.f64(b.seconds_levels);
  w.f64(b.seconds_redundant);
  w.f64(b.seconds_shape);
  for (std::size_t i = 0; i < (b.empty() ? 0 : b.levels.size()); ++i) {
    const format::LevelData& d = b.levels[i];
    const LevelCount& c = b.counts[i];
    w.u64(d.nodeCount());
    w.u64(c.redundant);
    w.u64(c.shape_full);
    for (int k = 0; k < 8; ++k) w.u64(c.shape_half_codes[k]);
    w.u64(c.normal_disagreements);
    w.u64(c.normal_clustered);
    w.bytes(d.masks.data(), d.masks.size());
    w.bytes(d.colors.data(), d.colors.size());
    for (const std::uint16_t nv : d.normals) {
      out->push_back(static_cast<std::uint8_t>(nv));
      out->push_back(static_cast<std::uint8_t>(nv >> 8));
    }
    w.bytes(d.slabs.data(), d.slabs.size());
  }
  w.u64(fnv1a64(out->data(), out->size()));
  return Error::ok();
}

Error indexBrick(const std::uint8_t* data, std::size_t size, BrickFileIndex* out, std::uint64_t* key,
                 std::uint32_t* index) {
  auto bad = [](const std::string& why) { return Error::make(ErrorCode::InvalidInput, "not a valid brick file: " + why); };
  if (size < 8 || std::memcmp(data, kBrickMagic, 8) != 0) return bad("wrong magic (not a brick file)");
  if (size < 20) return bad("truncated header");
  Reader r{data + 8, size - 8};
  const std::uint32_t version = r.u32();
  if (version != kBrickVersion) {
    return bad("version " + std::to_string(version) + ", this svo-bake reads version " + std::to_string(kBrickVersion));
  }
  std::uint64_t stored = 0;
  for (int i = 0; i < 8; ++i) stored |= std::uint64_t{data[size - 8 + static_cast<std::size_t>(i)]} << (8 * i);
  if (fnv1a64(data, size - 8) != stored) return bad("checksum mismatch (truncated or corrupted)");
  r.left -= 8;  // the checksum
  BrickFileIndex x;
  BrickResult& b = x.info;
  *index = r.u32();
  *key = r.u64();
  b.resolution = r.u32();
  b.level = r.u32();
  b.code = r.u64();
  const std::uint32_t levelCount = r.u32();
  const std::uint32_t slabs = r.u32();
  for (int k = 0; k < 3; ++k) b.root.color[k] = r.f32();
  for (int k = 0; k < 3; ++k) b.root.normal[k] = r.f32();
  b.root.morton = b.code;
  b.leaf_voxels = r.u64();
  b.shape_pairs = r.u64();
  b.voxelize.candidates = r.u64();
  b.voxelize.confirmed_search = r.u64();
  b.voxelize.rejected = r.u64();
  b.voxelize.closest_fallbacks = r.u64();
  b.voxelize.degenerate_triangles = r.u64();
  b.seconds_voxelize = r.f64();
  b.seconds_levels = r.f64();
  b.seconds_redundant = r.f64();
  b.seconds_shape = r.f64();
  if (!r.ok) return bad("truncated header");
  if (b.resolution == 0 || (b.resolution & (b.resolution - 1)) != 0 || b.resolution > kMaxResolution) {
    return bad("resolution " + std::to_string(b.resolution) + " is not a power of two in [1, 65536]");
  }
  const std::uint32_t n = levelOf(b.resolution);
  if (b.level > n || b.code >= (std::uint64_t{1} << (3 * b.level))) return bad("brick level or code out of the grid");
  if (levelCount != 0 && levelCount != n - b.level + 1) return bad("level count does not match the brick level");
  if (slabs > 1) return bad("bad shape flag");
  // An empty brick has no shape: serializeBrick writes 0 there, and a brick file holds exactly
  // what a brick job wrote (tests/fuzz/fuzz_brick.cpp checks the round trip).
  if (levelCount == 0 && slabs != 0) return bad("shape flag set on an empty brick");
  x.slabs = slabs != 0;
  // Skips n bytes that must be there; *at receives where they are.
  auto skip = [&r](std::uint64_t nbytes, const std::uint8_t** at) {
    if (!r.ok || nbytes > r.left) return r.ok = false;
    *at = r.p;
    r.p += nbytes;
    r.left -= static_cast<std::size_t>(nbytes);
    return true;
  };
  std::uint64_t expect = 1;  // nodes of the next level
  for (std::uint32_t i = 0; i < levelCount; ++i) {
    const bool leaf = i + 1 == levelCount;
    LevelCount c;
    const std::uint64_t offset = static_cast<std::uint64_t>(r.p - data);
    const std::uint64_t nodes = r.u64();
    const std::uint64_t redundantCount = r.u64();
    c.shape_full = r.u64();
    for (int k = 0; k < 8; ++k) c.shape_half_codes[k] = r.u64();
    c.normal_disagreements = r.u64();
    c.normal_clustered = r.u64();
    if (!r.ok) return bad("truncated at level " + std::to_string(b.level + i));
    if (nodes != expect || nodes > format::kMaxNodesPerLevel) {
      return bad("level " + std::to_string(b.level + i) + " has " + std::to_string(nodes) + " nodes, the level above gives " +
                 std::to_string(expect));
    }
    // Each node takes at least 3 colour + 2 normal bytes: refuse counts the file cannot hold
    // before allocating for them.
    if (nodes * 5 > r.left) return bad("truncated at level " + std::to_string(b.level + i));
    const std::uint8_t *masks = nullptr, *colors = nullptr, *normals = nullptr, *slabBytes = nullptr;
    if (!leaf && !skip(nodes, &masks)) return bad("truncated masks");
    if (!skip(3 * nodes, &colors)) return bad("truncated colours");
    if (!skip(2 * nodes, &normals)) return bad("truncated normals");
    if (slabs && !skip(nodes, &slabBytes)) return bad("truncated slabs");
    std::uint64_t children = 0, redundant = 0;
    for (std::uint64_t k = 0; k < (leaf ? 0 : nodes); ++k) {
      if (masks[k] == 0) return bad("a node without children at level " + std::to_string(b.level + i));
      children += static_cast<unsigned>(__builtin_popcount(masks[k]));
      redundant += 8u - static_cast<unsigned>(__builtin_popcount(masks[k]));
    }
    if (redundantCount != redundant) return bad("redundant count does not match the masks at level " + std::to_string(b.level + i));
    // What checkTree refuses in a merged tree; the streaming merge has no tree to check.
    for (std::uint64_t k = 0; k < (slabs ? nodes : 0); ++k)
      if (!format::isCanonicalSlab(slabBytes[k])) return bad("a slab byte is not canonical at level " + std::to_string(b.level + i));
    if (i == 0) {
      x.root_mask = leaf ? 0 : masks[0];
      for (int k = 0; k < 3; ++k) x.root_color[k] = colors[k];
      x.root_normal = static_cast<std::uint16_t>(normals[0] | (normals[1] << 8));
      x.root_slab = slabs ? slabBytes[0] : 0;
    }
    c.nodes = nodes;
    c.redundant = redundant;
    expect = children;
    b.counts.push_back(c);
    x.offsets.push_back(offset);
  }
  if (r.left != 0) return bad(std::to_string(r.left) + " trailing bytes");
  if (levelCount > 0 && b.leaf_voxels != b.counts.back().nodes) return bad("leaf count does not match");
  x.file_size = size;
  x.checksum = stored;
  *out = std::move(x);
  return Error::ok();
}

namespace {
// Bytes of a brick file's level record: the 13 counters, then the arrays.
constexpr std::uint64_t kLevelRecordHead = 13 * 8;
std::uint64_t levelRecordBytes(std::uint64_t nodes, bool leaf, bool slabs) {
  return kLevelRecordHead + (leaf ? 0 : nodes) + 5 * nodes + (slabs ? nodes : 0);
}
}  // namespace

Error parseBrick(const std::uint8_t* data, std::size_t size, BrickResult* out, std::uint64_t* key,
                 std::uint32_t* index) {
  BrickFileIndex x;
  if (Error e = indexBrick(data, size, &x, key, index)) return e;
  BrickResult b = std::move(x.info);
  for (std::size_t i = 0; i < b.counts.size(); ++i) {
    const bool leaf = i + 1 == b.counts.size();
    const std::uint64_t nodes = b.counts[i].nodes;
    const std::uint8_t* p = data + x.offsets[i] + kLevelRecordHead;
    format::LevelData d;
    if (!leaf) {
      d.masks.assign(p, p + nodes);
      p += nodes;
    }
    d.colors.assign(p, p + 3 * nodes);
    p += 3 * nodes;
    d.normals.resize(nodes);
    for (std::uint64_t k = 0; k < nodes; ++k) d.normals[k] = static_cast<std::uint16_t>(p[2 * k] | (p[2 * k + 1] << 8));
    p += 2 * nodes;
    if (x.slabs) d.slabs.assign(p, p + nodes);
    b.levels.push_back(std::move(d));
  }
  *out = std::move(b);
  return Error::ok();
}

Error indexBrickFile(const std::string& path, BrickFileIndex* out, std::uint64_t* key, std::uint32_t* index) {
  const int fd = open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    return Error::make(ErrorCode::IoError, path + ": cannot open: " + std::strerror(err));
  }
  struct stat st {};
  if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    const int err = errno;
    close(fd);
    return Error::make(ErrorCode::IoError, path + ": read error" + (S_ISREG(st.st_mode) ? std::string(": ") + std::strerror(err) : std::string(" (not a regular file)")));
  }
  const std::size_t size = static_cast<std::size_t>(st.st_size);
  if (size == 0) {
    close(fd);
    return indexBrick(nullptr, 0, out, key, index);
  }
  void* map = mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
  const int err = errno;
  close(fd);
  if (map == MAP_FAILED) return Error::make(ErrorCode::IoError, path + ": read error: " + std::strerror(err));
  madvise(map, size, MADV_SEQUENTIAL);
  Error e = indexBrick(static_cast<const std::uint8_t*>(map), size, out, key, index);
  munmap(map, size);
  return e;
}

StreamingMerge::StreamingMerge(const MergeSpec& spec) : spec_(spec) {
  finest_ = levelOf(spec.grid.resolution);
  stats_.levels.assign(finest_ + 1, LevelCount{});
}

Error StreamingMerge::add(const std::string& path, BrickFileIndex&& x) {
  const BrickResult& brick = x.info;
  if (brick.resolution != spec_.grid.resolution || brick.level != spec_.level) {
    return Error::make(ErrorCode::InvalidArgument, "brick " + std::to_string(brick.code) +
                                                       " is of another grid or brick level");
  }
  if (haveLast_ && brick.code <= last_) {
    return Error::make(ErrorCode::InvalidArgument,
                       "brick " + std::to_string(brick.code) + " comes after brick " + std::to_string(last_));
  }
  haveLast_ = true;
  last_ = brick.code;
  const bool slabs = spec_.shape == BakeOptions::Shape::Slab;
  if (!x.empty() && (brick.counts.size() != finest_ - spec_.level + 1 || x.offsets.size() != brick.counts.size() ||
                     brick.counts[0].nodes != 1 || brick.root.morton != brick.code || x.slabs != slabs)) {
    return Error::make(ErrorCode::InvalidArgument, "brick " + std::to_string(brick.code) +
                                                       " does not match the merge (levels, root or shape)");
  }
  addBrickStats(brick, &stats_);
  if (x.empty()) return Error::ok();
  for (std::size_t l = spec_.level; l <= finest_; ++l) {
    if (stats_.levels[l].nodes > spec_.max_nodes_per_level) {
      // The running total of the bricks so far: the bake stops here, not after the last brick.
      return Error::make(ErrorCode::OverBudget, "level " + std::to_string(l) + " has " +
                                                    std::to_string(stats_.levels[l].nodes) +
                                                    " nodes, more than the format's " +
                                                    std::to_string(spec_.max_nodes_per_level) +
                                                    " per level; lower the resolution");
    }
  }
  {
    std::vector<std::uint64_t> counts;
    for (const LevelCount& c : stats_.levels) counts.push_back(c.nodes);
    if (Error e = checkMergeCounts(counts)) return e;
  }
  Brick b;
  b.path = path;
  b.file_size = x.file_size;
  b.checksum = x.checksum;
  b.offsets = std::move(x.offsets);
  for (const LevelCount& c : brick.counts) b.nodes.push_back(c.nodes);
  bricks_.push_back(std::move(b));
  roots_.push_back(brick.root);
  rootLevel_.colors.insert(rootLevel_.colors.end(), x.root_color.begin(), x.root_color.end());
  rootLevel_.normals.push_back(x.root_normal);
  if (finest_ > spec_.level) rootLevel_.masks.push_back(x.root_mask);
  if (x.slabs) rootLevel_.slabs.push_back(x.root_slab);
  return Error::ok();
}

namespace {

// One level's content streamed in pieces (node order), with the value that runs across pieces:
// the rank blocks (children before each 8-node block).
class LevelStream {
 public:
  LevelStream(format::StreamWriter* w, std::uint32_t level, bool leaf, bool slabs)
      : w_(w), level_(level), leaf_(leaf), slabs_(slabs) {}
  // n nodes: masks (n, null on the leaf level), colours (3n), normals (2n, little-endian), slabs
  // (n, or null without shapes).
  format::Error piece(const std::uint8_t* masks, const std::uint8_t* colors, const std::uint8_t* normals,
                      const std::uint8_t* slabs, std::uint64_t n) {
    using format::SectionType;
    const std::size_t nn = static_cast<std::size_t>(n);
    if (!leaf_) {
      if (format::Error e = w_->append(SectionType::Masks, level_, masks, nn)) return e;
      scratch_.clear();
      for (std::size_t i = 0; i < nn; ++i) {
        if (nodes_ % format::kRankBlock == 0) {
          for (int k = 0; k < 4; ++k) scratch_.push_back(static_cast<std::uint8_t>(children_ >> (8 * k)));
        }
        children_ += static_cast<unsigned>(__builtin_popcount(masks[i]));
        ++nodes_;
      }
      if (format::Error e = w_->append(SectionType::Ranks, level_, scratch_.data(), scratch_.size())) return e;
    }
    if (format::Error e = w_->append(SectionType::Colors, level_, colors, 3 * nn)) return e;
    if (format::Error e = w_->append(SectionType::Normals, level_, normals, 2 * nn)) return e;
    if (slabs_) {
      if (format::Error e = w_->append(SectionType::Shape, level_, slabs, nn)) return e;
    }
    return {};
  }

 private:
  format::StreamWriter* w_;
  std::uint32_t level_;
  bool leaf_, slabs_;
  std::uint64_t nodes_ = 0, children_ = 0;
  std::vector<std::uint8_t> scratch_;
};

Error formatError(const format::Error& e) {
  return Error::make(e.status == format::Status::IoError ? ErrorCode::IoError : ErrorCode::Internal, e.message);
}

bool preadAll(int fd, std::uint8_t* p, std::size_t n, std::uint64_t offset) {
  while (n > 0) {
    const ssize_t r = pread(fd, p, n, static_cast<off_t>(offset));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) return false;
    p += r;
    n -= static_cast<std::size_t>(r);
    offset += static_cast<std::uint64_t>(r);
  }
  return true;
}

}  // namespace

Error StreamingMerge::write(const std::string& output, format::StagedFiles* staged, BakeStats* statsOut,
                            Progress* progress, std::uint64_t* fileBytes, std::vector<format::SectionEntry>* sections) {
  auto failed = [&](Error e) {
    staged->discard();
    return e;
  };
  if (roots_.empty()) return failed(Error::make(ErrorCode::InvalidInput, "no brick has a leaf voxel"));
  const std::uint32_t B = spec_.level;
  const bool slabs = spec_.shape == BakeOptions::Shape::Slab;
  // The levels above B in memory (at most one node per brick on each), from the roots.
  format::Tree t;
  t.resolution = spec_.grid.resolution;
  t.levels.assign(finest_ + 1, format::LevelData{});
  t.levels[B] = std::move(rootLevel_);
  rootLevel_ = format::LevelData{};
  if (Error e = finishUpperLevels(spec_, finest_, std::move(roots_), &t, &stats_, progress)) return failed(e);
  roots_.clear();
  format::StreamLayout layout;
  for (std::uint32_t l = 0; l <= finest_; ++l) layout.nodes.push_back(l < B ? t.levels[l].nodeCount() : stats_.levels[l].nodes);
  if (Error e = checkMergeCounts(layout.nodes)) return failed(e);
  layout.shaped = slabs;
  layout.flags = t.flags;
  for (int a = 0; a < 3; ++a) {
    layout.bounds_min[a] = t.bounds_min[a];
    layout.bounds_max[a] = t.bounds_max[a];
    layout.grid_origin[a] = t.grid_origin[a];
  }
  layout.voxel_size = t.voxel_size;
  layout.metadata = t.metadata;
  format::StreamWriter w;
  if (format::Error e = w.open(output, layout)) return failed(formatError(e));
  if (progress) progress->start("write");
  struct EndGuard {
    Progress* p;
    ~EndGuard() {
      if (p) p->end();
    }
  } guard{progress};
  std::vector<std::uint8_t> normals;
  for (std::uint32_t l = 0; l < B; ++l) {
    const format::LevelData& d = t.levels[l];
    LevelStream ls(&w, l, false, slabs);
    normals.resize(2 * d.normals.size());
    for (std::size_t i = 0; i < d.normals.size(); ++i) {
      normals[2 * i] = static_cast<std::uint8_t>(d.normals[i]);
      normals[2 * i + 1] = static_cast<std::uint8_t>(d.normals[i] >> 8);
    }
    if (format::Error e = ls.piece(d.masks.data(), d.colors.data(), normals.data(), d.slabs.data(), d.nodeCount())) {
      return failed(formatError(e));
    }
  }
  t = format::Tree{};
  // Levels B..N: each brick's piece of the level in brick order, one level record read at a time.
  std::vector<std::uint8_t> rec;
  std::vector<std::uint64_t> expect(bricks_.size(), 1);  // nodes of this level per brick, from the masks above
  // Each brick's checksum again, over the bytes this pass reads: the records of one brick come
  // in file order (level B's preceded by the header), so one running FNV-1a per brick covers the
  // whole file but its checksum, and a brick rewritten after add() with the same structure but
  // other colours, normals or slabs is refused before the output is committed.
  std::vector<std::uint64_t> hash(bricks_.size(), kFnv1aOffset);
  const std::uint64_t steps = static_cast<std::uint64_t>(finest_ - B + 1) * bricks_.size();
  std::uint64_t step = 0;
  for (std::uint32_t l = B; l <= finest_; ++l) {
    const bool leaf = l == finest_;
    const std::size_t i = l - B;
    LevelStream ls(&w, l, leaf, slabs);
    for (std::size_t k = 0; k < bricks_.size(); ++k, ++step) {
      if (progress && !progress->poll(static_cast<float>(step) / static_cast<float>(steps))) {
        return failed(Error::make(ErrorCode::Cancelled, "merge cancelled"));
      }
      const Brick& b = bricks_[k];
      const std::uint64_t n = b.nodes[i];
      const std::uint64_t f = leaf ? 0 : 8 * n - b.nodes[i + 1];
      const std::uint64_t bytes = levelRecordBytes(n, leaf, slabs);
      auto changed = [&](const std::string& why) {
        return failed(Error::make(ErrorCode::InvalidInput,
                                  b.path + ": changed since it was checked (" + why + " at level " + std::to_string(l) + ")"));
      };
      if (n != expect[k]) return changed("node count");
      if (b.offsets[i] + bytes > b.file_size) return changed("size");
      const std::uint64_t from = i == 0 ? 0 : b.offsets[i];  // level B's record: the header too
      const std::uint64_t head = b.offsets[i] - from;
      rec.resize(static_cast<std::size_t>(head + bytes));
      const int fd = open(b.path.c_str(), O_RDONLY | O_CLOEXEC);
      if (fd < 0) {
        const int err = errno;
        return failed(Error::make(ErrorCode::IoError, b.path + ": cannot read: " + std::strerror(err)));
      }
      struct stat st {};
      const bool sameSize = fstat(fd, &st) == 0 && static_cast<std::uint64_t>(st.st_size) == b.file_size;
      const bool ok = sameSize && preadAll(fd, rec.data(), rec.size(), from);
      const int err = errno;
      close(fd);
      if (!sameSize) return changed("size");
      if (!ok) return failed(Error::make(ErrorCode::IoError, b.path + ": cannot read: " + std::strerror(err)));
      hash[k] = fnv1a64(rec.data(), rec.size(), hash[k]);
      if (leaf && (b.offsets[i] + bytes + 8 != b.file_size || hash[k] != b.checksum)) return changed("checksum");
      const std::uint8_t* r0 = rec.data() + head;
      std::uint64_t rn = 0, rf = 0;
      for (int q = 0; q < 8; ++q) {
        rn |= std::uint64_t{r0[q]} << (8 * q);
        rf |= std::uint64_t{r0[8 + q]} << (8 * q);
      }
      if (rn != n || rf != f) return changed("counts");
      const std::uint8_t* p = r0 + kLevelRecordHead;
      const std::uint8_t* masks = leaf ? nullptr : p;
      p += leaf ? 0 : n;
      const std::uint8_t* colors = p;
      const std::uint8_t* nrm = colors + 3 * n;
      const std::uint8_t* slabBytes = slabs ? nrm + 2 * n : nullptr;
      // What indexBrick checked and the output's structure relies on, again on these bytes.
      if (!leaf) {
        std::uint64_t children = 0;
        for (std::uint64_t q = 0; q < n; ++q) {
          if (masks[q] == 0) return changed("a node without children");
          children += static_cast<unsigned>(__builtin_popcount(masks[q]));
        }
        if (children != b.nodes[i + 1]) return changed("masks");
        expect[k] = children;
      }
      for (std::uint64_t q = 0; q < (slabs ? n : 0); ++q)
        if (!format::isCanonicalSlab(slabBytes[q])) return changed("slab byte");
      if (format::Error e = ls.piece(masks, colors, nrm, slabBytes, n)) return failed(formatError(e));
    }
  }
  if (format::Error e = w.finish(staged)) return failed(formatError(e));
  if (fileBytes) *fileBytes = w.fileSize();
  if (sections) *sections = w.sections();
  if (statsOut) *statsOut = std::move(stats_);
  return Error::ok();
}

}  // namespace svo::bake
