// svo/bake/brick.h
// Brief: the bricked bake (issue 19): the grid cut into bricks, each voxelized and built into its
// levels alone, then merged bottom-up into the one tree, byte-identical to bake()'s.
//
// Bricks: a brick is the subtree under one node of level B (the brick level, 0 = the whole grid):
// the cells [b * S, (b + 1) * S) per axis, S = resolution >> B, b the node's coordinates; bricks
// are numbered in Morton order of those nodes, so that concatenating the bricks' levels B..N in
// that order gives each level of the whole tree in Morton order. planBricks lists the bricks some
// triangle reaches (its bounding box grown by one cell, which holds every cell the voxelizer's
// overlap and distance tests can touch), with the triangle count and a voxel estimate per brick.
//
// Why the bytes are bake()'s: a brick's cells are voxelized with VoxelizeOptions::region (every
// triangle whose reach meets the brick is considered, with its scene-wide index, so the attribute
// triangle is the same minimum as in a whole-grid run); levels B..N of a brick depend only on its
// leaves, and buildLevels is the same code for both; fade directions are not stored (format 1.2:
// they follow from each node's mask); slabs of leaves only on the
// triangles overlapping the leaf, and of parents only on their children. The levels above B are
// built from the bricks' roots in full precision (buildUpperLevels, computeParentShapes) exactly
// as bake() builds them from the same values.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "svo/bake/bake.h"

namespace svo::bake {

// Memory model of the bricked bake (resident bytes, docs/BAKE.md "Bricked bake"): one brick costs
// what bake() costs for its voxels (kPeakBytesPerVoxel each, plus the scene and kPeakBytesFixed);
// the streaming merge (StreamingMerge) costs kMergeBytesPerVoxel per leaf voxel of the largest
// brick (one level record of a brick file read at a time: mask, colour, normal and slab bytes,
// about 7 per leaf, times two for the read buffer and the pieces built from it), plus
// kMergeBytesPerBrick per brick (its offsets, counts, root and the levels above it) and
// kMergeBytesFixed (the writer's per-section buffers): no term grows with the whole bake.
inline constexpr std::uint64_t kMergeBytesPerVoxel = 16;
inline constexpr std::uint64_t kMergeBytesPerBrick = 512;
inline constexpr std::uint64_t kMergeBytesFixed = std::uint64_t{2} << 20;
// What the bricked bake holds besides the voxels, for the estimates of planBricks / BrickPass
// (docs/BAKE.md, "Bricked bake", memory model). A brick is baked from its triangle file alone, so
// a brick holds its own triangles, not the scene's; the whole input is held (imported, or a
// streamed PLY's vertex array) only while the plan writes the triangle files.
struct BrickMemory {
  std::uint64_t plan_bytes = 0;          // the plan step's input in memory (the Scene, or a PLY's vertices)
  std::uint64_t shared_bytes = 0;        // what every brick's Scene holds whatever its triangles (textures)
  std::uint64_t bytes_per_triangle = 0;  // per triangle of a brick: its Scene arrays (vertices unshared)
                                         // and the larger of its triangle-file record and the voxelizer's copy
  std::uint64_t record_bytes = 0;        // a triangle's record in a triangle file (the largest part's)
  std::uint64_t buffer_bytes = 0;        // the triangle writer's buffer (brickTriangleBufferBytes)
};
// The triangle writer's buffer for a memory limit: max_memory / 64, between 1 and 64 MiB (the
// files' bytes do not depend on it).
std::size_t brickTriangleBufferBytes(std::uint64_t max_memory);
// BrickMemory of a scene in memory (`whole` is planBake's plan of it; max_memory sizes the buffer).
BrickMemory brickMemory(const Scene& scene, const BakePlan& whole, std::uint64_t max_memory);
// The finest brick level planBricks accepts (8^10 bricks).
inline constexpr std::uint32_t kMaxBrickLevel = 10;
// chooseBrickLevel keeps bricks at least 2^kMinBrickBits cells per side (32).
inline constexpr std::uint32_t kMinBrickBits = 5;

struct BrickPlan {
  BakePlan bake;                 // the whole bake's grid and estimates (planBake, memory unchecked)
  std::uint32_t level = 0;       // the brick level B
  std::vector<std::uint64_t> codes;             // level-B Morton codes of the bricks, ascending
  std::vector<std::uint64_t> triangles;         // per brick: triangles whose reach meets it
  std::vector<std::uint64_t> estimated_voxels;  // per brick: leaf voxel estimate
  // The estimates (BrickMemory): one brick job baking from its triangle file (the brick whose
  // triangles and voxels cost most); the streaming merge alone; the plan writing the triangle
  // files (the input in memory, the writer's buffer); in one process the largest of the three,
  // with the merge's per-brick index.
  std::uint64_t estimated_brick_peak_bytes = 0;
  std::uint64_t estimated_merge_peak_bytes = 0;
  std::uint64_t estimated_plan_peak_bytes = 0;
  std::uint64_t estimated_peak_bytes = 0;
};

// Lists the bricks of level `level` (0..min(kMaxBrickLevel, log2 resolution)). Checks the voxel
// budget like planBake, not the memory budget (that is what choosing the level is for).
// Errors: those of planBake, InvalidArgument (level), InvalidInput (bad index or position).
Error planBricks(const BakeOptions& options, const Scene& scene, std::uint32_t level, BrickPlan* plan);

// The coarsest brick level (1 .. log2(resolution) - kMinBrickBits, at most kMaxBrickLevel; 1 on
// grids under 64^3) whose one-process bricked bake (estimated_peak_bytes) fits in `max_memory`;
// OverBudget (the finest level's estimate in the message) when none does, at once when the
// plan's input (the scene) or the bricks' shared part and the fixed costs alone exceed it.
Error chooseBrickLevel(const BakeOptions& options, const Scene& scene, std::uint64_t max_memory, BrickPlan* plan);
// chooseBrickLevel's rule on the whole bake's plan `whole`, planning each level with `plan_level`
// (planBricks on a scene in memory, or a streamed pass); `memory` is what those plans assume.
Error chooseBrickLevelWith(const BakePlan& whole, std::uint64_t max_memory, const BrickMemory& memory,
                           const std::function<Error(std::uint32_t, BrickPlan*)>& plan_level, BrickPlan* plan);

// One brick's part of the tree.
struct BrickResult {
  std::uint32_t resolution = 0;
  std::uint32_t level = 0;   // B
  std::uint64_t code = 0;    // the brick's node at level B
  // Levels B..N of the brick's subtree (levels[0] = level B, one node); empty when no cell of the
  // brick is on (a triangle came near it but touches none of its cells).
  std::vector<format::LevelData> levels;
  Leaf root;                       // levels[0]'s node in full precision (morton = code)
  std::vector<LevelCount> counts;  // per level B..N, as BakeStats::levels
  VoxelizeStats voxelize;
  std::uint64_t leaf_voxels = 0;
  std::uint64_t shape_pairs = 0;
  double seconds_voxelize = 0, seconds_levels = 0, seconds_redundant = 0, seconds_shape = 0;
  bool empty() const { return levels.empty(); }
};

// Bakes brick `code` of level `level` on `grid` (the plan's): voxelize the brick's cells, build
// its levels down to its root and (Shape::Slab) slabs. Runs on a task_arena of
// options.threads threads. Same scene, grid and brick give the same result for any thread count.
// Errors: those of voxelize/buildLevels/computeShapes, InvalidArgument (level or code).
Error bakeBrick(const BakeOptions& options, const Scene& scene, const GridSpec& grid, std::uint32_t level,
                std::uint64_t code, BrickResult* out, Progress* progress);

// What the merge needs besides the bricks (the plan's grid, the scene's bounds, the metadata).
struct MergeSpec {
  GridSpec grid;
  std::uint32_t level = 0;
  std::array<float, 3> bounds_min{0, 0, 0};
  std::array<float, 3> bounds_max{0, 0, 0};
  BakeOptions::Shape shape = BakeOptions::Shape::Slab;
  std::string metadata;
  // The most nodes a level may hold: the format's limit (tests lower it to reach the refusal).
  std::uint64_t max_nodes_per_level = format::kMaxNodesPerLevel;
};
struct BrickPlan;
// The merge of `plan`'s bricks for a bake of `options` whose scene has these bounds.
MergeSpec mergeSpecFor(const BakeOptions& options, const BrickPlan& plan, const std::array<float, 3>& bounds_min,
                       const std::array<float, 3>& bounds_max);

// The format's node-count limits (format::nodeLimitError: per level and over the file) on a
// merge's counts, per level, root first (levels not counted yet 0): OverBudget naming the level
// or the total and the limit, e.g. "level 14 has N nodes, more than the format's 4294967295 per
// level". BrickMerger and StreamingMerge check the levels B..N as bricks come (StreamingMerge
// after each brick, BrickMerger in finish()) and every level once the levels above B are built,
// so a bake over the limits stops before its output is written.
Error checkMergeCounts(const std::vector<std::uint64_t>& nodes);

// Assembles the tree from bricks added in ascending code order (each brick's data is moved in and
// the brick can be freed), then builds the levels above B in finish().
class BrickMerger {
 public:
  explicit BrickMerger(const MergeSpec& spec);
  // InvalidArgument when the brick does not belong to the spec (resolution, level, shape) or is
  // not after the previous one. An empty brick is accepted and adds nothing.
  Error add(BrickResult&& brick);
  // The levels above B and their slabs; checkTree. On success *tree is the tree
  // bake() gives and *stats its counters (plan left default; voxelize counters summed over the
  // bricks). InvalidInput when no brick had a voxel; OverBudget past the format's node limits
  // (checkMergeCounts).
  Error finish(format::Tree* tree, BakeStats* stats, Progress* progress);

 private:
  MergeSpec spec_;
  std::uint32_t finest_ = 0;
  bool haveLast_ = false;
  std::uint64_t last_ = 0;
  format::Tree tree_;
  std::vector<Leaf> roots_;
  BakeStats stats_;
};

// planBricks/chooseBrickLevel's plan, every brick in order, the merge: bake() in bricks, in this
// process, the tree in memory (BrickMerger: every brick's levels stay resident, so its memory
// grows with the whole bake; svo-bake --max-memory instead writes the bricks to files and runs
// StreamingMerge). The result equals bake()'s (same tree, same bytes). Progress: each brick's stages
// (voxelize, levels, ...) in turn, then the merge's; cancellation is polled within each brick.
Error bakeBricked(const BakeOptions& options, const Scene& scene, const BrickPlan& plan, format::Tree* tree,
                  BakeStats* stats, Progress* progress);

// ---- Brick files (svo-bake --brick / --merge) --------------------------------------------------
// A brick file holds one BrickResult, the brick's index in its plan and the plan's key (a hash
// of the input and the flags, so that a brick of another bake is refused). Little-endian; an
// FNV-1a 64 checksum of everything before it at the end. docs/BAKE.md, "Brick files".
Error serializeBrick(const BrickResult& brick, std::uint64_t key, std::uint32_t index, std::vector<std::uint8_t>* out);
// Validates before use: magic, version, checksum, every count against the bytes left, the tree
// structure (one root, masks non-zero and matching the next level's count, redundant count,
// slab count, slab bytes canonical). InvalidInput with the reason.
Error parseBrick(const std::uint8_t* data, std::size_t size, BrickResult* out, std::uint64_t* key,
                 std::uint32_t* index);

// ---- The streaming merge (svo-bake --merge, --max-memory) --------------------------------------
// A brick file checked exactly as parseBrick checks it (same errors), its arrays not copied:
// `info` is parseBrick's result with `levels` left empty (counts, root, counters set), and
// `offsets` says where each level's record starts in the file.
struct BrickFileIndex {
  BrickResult info;                    // levels empty; counts per level B..N (empty: an empty brick)
  std::vector<std::uint64_t> offsets;  // per level B..N: byte offset of the level's record
  std::uint64_t file_size = 0;
  std::uint64_t checksum = 0;  // the file's stored FNV-1a 64 of its bytes before the checksum
  bool slabs = false;
  // Level B's one node as stored (the levels above are built from `info.root` and these).
  std::uint8_t root_mask = 0, root_slab = 0;
  std::uint16_t root_normal = 0;
  std::array<std::uint8_t, 3> root_color{0, 0, 0};
  bool empty() const { return info.counts.empty(); }
};
Error indexBrick(const std::uint8_t* data, std::size_t size, BrickFileIndex* out, std::uint64_t* key,
                 std::uint32_t* index);
// indexBrick on a file (mapped, then unmapped: one brick's bytes resident at a time). IoError
// "<path>: cannot open: <reason>" / "<path>: read error..." for a missing or unreadable file;
// indexBrick's InvalidInput otherwise.
Error indexBrickFile(const std::string& path, BrickFileIndex* out, std::uint64_t* key, std::uint32_t* index);

// The merge of BrickMerger, written straight to the output file instead of built in memory: what
// stays resident is the bricks' roots and per-brick offsets and counts (about 300 bytes a brick),
// the levels above B (one node per brick at most on each) and one brick level at a time, so the
// merge's memory no longer grows with the whole bake (docs/BAKE.md, "Bricked bake"). The bytes
// are BrickMerger's + serialize()'s: format::StreamWriter lays out the sections from the summed
// counts, every running value across bricks (ranks, checksums) is carried from one
// brick's piece to the next, and the upper levels come from the same code as finish().
class StreamingMerge {
 public:
  explicit StreamingMerge(const MergeSpec& spec);
  // The next brick, as indexBrickFile gave it (`path` is read again by write()). InvalidArgument
  // as BrickMerger::add (another grid, level or shape, out of order); OverBudget as soon as the
  // bricks added so far hold more nodes on a level than spec.max_nodes_per_level (the message
  // names the level, the count and the limit), so a bake over the format's limit stops at the
  // brick that passes it, not at the end; OverBudget too when the levels pass the format's node
  // limits, per level or in all (checkMergeCounts). An empty brick adds nothing.
  Error add(const std::string& path, BrickFileIndex&& brick);
  // Builds the levels above B, then writes the file: a temporary beside `output`, handed to
  // `staged` on success (renamed by its commit()); on failure nothing is left and `staged` is
  // discarded. Every brick is read again, level by level (one pread of one level's record at a
  // time), and must still hold what add() indexed: InvalidInput "<file>: changed since it was
  // checked (...)" otherwise, IoError when it cannot be read. *stats as BrickMerger::finish;
  // sections (may be null) receives the written file's section table and *fileBytes its size.
  Error write(const std::string& output, format::StagedFiles* staged, BakeStats* stats, Progress* progress,
              std::uint64_t* fileBytes, std::vector<format::SectionEntry>* sections = nullptr);

 private:
  struct Brick {
    std::string path;
    std::uint64_t file_size = 0;
    std::uint64_t checksum = 0;          // BrickFileIndex::checksum, verified again by write()
    std::vector<std::uint64_t> offsets;  // per level B..N
    std::vector<std::uint64_t> nodes;    // per level B..N
  };
  MergeSpec spec_;
  std::uint32_t finest_ = 0;
  bool haveLast_ = false;
  std::uint64_t last_ = 0;
  std::vector<Brick> bricks_;
  std::vector<Leaf> roots_;
  format::LevelData rootLevel_;  // level B as stored: one node per brick
  BakeStats stats_;
};

// FNV-1a 64 of bytes, continuing from `h` (the plan key, brick and triangle file checksums).
inline constexpr std::uint64_t kFnv1aOffset = 0xcbf29ce484222325ull;
std::uint64_t fnv1a64(const void* data, std::size_t size, std::uint64_t h = kFnv1aOffset);

// ---- The plan's triangle pass and brick triangle files (svo-bake --plan / --brick) -------------
// planBricks' first pass, one triangle at a time, so that a plan can stream its triangles from disk
// (planBricksPly below) instead of holding the scene. Per brick it keeps the triangle count and the
// area sum (in triangle order), not one entry per (triangle, brick) pair, so its memory grows with
// the bricks reached, not with the triangles.
class BrickPass {
 public:
  // `bake` is the whole bake's plan (planBake or its streamed equivalent); `level` as planBricks;
  // `max_pairs`: OverBudget once more (triangle, brick) pairs than that are reached; `memory`:
  // what finish()'s memory estimates assume (a pass that only lists bricks may leave it empty).
  BrickPass(const BakePlan& bake, std::uint32_t level, std::uint64_t max_pairs, const BrickMemory& memory = {});
  // One triangle of the scene, in scene order (world positions). *codes gets the level-`level`
  // codes of the bricks its reach meets, ascending; empty when the triangle is degenerate on the
  // grid (zero area in grid space: the voxelizer skips it too, *degenerate = true) or outside.
  // InvalidInput for a non-finite vertex, OverBudget past max_pairs.
  Error add(const std::array<float, 3>& a, const std::array<float, 3>& b, const std::array<float, 3>& c,
            std::vector<std::uint64_t>* codes, bool* degenerate);
  // The plan: codes, triangles, estimated voxels and the memory estimates, as planBricks.
  void finish(BrickPlan* plan) const;
  std::uint64_t kept() const { return kept_; }            // triangles the voxelizer keeps
  std::uint64_t degenerate() const { return degenerate_; }  // triangles it skips

 private:
  struct Acc {
    std::uint64_t triangles = 0;
    double area = 0;
  };
  BakePlan bake_;
  BrickMemory memory_;
  std::uint32_t level_ = 0, shift_ = 0;
  std::uint64_t max_pairs_ = 0, pairs_ = 0, kept_ = 0, degenerate_ = 0;
  std::unordered_map<std::uint64_t, Acc> bricks_;
};

// The (triangle, brick) pair limit of planBricks' pass: 16 per triangle of `whole` (at least 2^24),
// whatever the memory limit (the pass holds per-brick sums, not pairs).
std::uint64_t brickPairLimit(const BakePlan& whole);

// Brick triangle files. `--plan` writes, beside the manifest, one shared scene file (the parts'
// names, materials and attribute layout, the textures, and the whole scene's counts the voxelizer
// depends on) and per brick one triangle file: every triangle whose reach meets the brick (the
// set BrickPass counts), in scene order, with its scene-wide index, its part and its three
// vertices' positions and attributes (normals, linear colours, uvs: those its part has). A brick
// job then builds its Scene from these two files alone (loadBrickScene) and bakes the same bytes
// as from the whole scene. Layouts: docs/BAKE.md, "Brick triangle files".
struct BrickSceneInfo {
  std::uint64_t key = 0;               // the plan key
  std::uint64_t whole_triangles = 0;   // BrickPass::kept() of the whole scene
  std::uint64_t whole_degenerate = 0;  // BrickPass::degenerate() of the whole scene
};
// The scene file's bytes: `scene`'s parts (names, materials, which attributes), materials and
// textures, no triangles.
void serializeBrickSceneFile(const Scene& scene, const BrickSceneInfo& info, std::vector<std::uint8_t>* out);

// Writes the brick triangle files of one plan incrementally: add() buffers records in memory
// (at most `buffer_bytes` in all) and appends them to per-brick temporaries when the buffer is
// full, so memory does not grow with the triangle count; finish() completes each file and renames
// it to `<dir>/<stem>.tris-KKKKK.svot` (K = the brick's index in the plan). On failure or
// destruction before finish() the temporaries are removed. The bytes do not depend on the buffer
// size.
class BrickTriangleWriter {
 public:
  BrickTriangleWriter(std::string dir, std::string stem, const BrickSceneInfo& info, std::uint32_t level,
                      std::size_t buffer_bytes = std::size_t{64} << 20);
  ~BrickTriangleWriter();
  BrickTriangleWriter(const BrickTriangleWriter&) = delete;
  BrickTriangleWriter& operator=(const BrickTriangleWriter&) = delete;
  // The scene file's checksum, recorded in every triangle file's trailer (set before finish()).
  void setSceneChecksum(std::uint64_t checksum) { scene_checksum_ = checksum; }
  // Triangle `index` (scene-wide, ascending over calls) of part `part` for the bricks `codes`:
  // positions, and normals/colours/uvs where non-null (3 each). IoError naming the file.
  Error add(const std::vector<std::uint64_t>& codes, std::uint64_t index, std::uint32_t part,
            const std::array<float, 3>* positions, const std::array<float, 3>* normals,
            const std::array<float, 4>* colors, const std::array<float, 2>* uvs);
  // `plan` must list exactly the bricks add() reached. *names: the file names (no directory).
  Error finish(const BrickPlan& plan, std::vector<std::string>* names);

 private:
  struct Open {
    std::uint64_t hash = 0, count = 0, bytes = 0;
  };
  Error flush();
  std::string tempName(std::uint64_t code) const;
  std::string dir_, stem_;
  BrickSceneInfo info_;
  std::uint32_t level_;
  std::size_t buffer_bytes_;
  std::uint64_t scene_checksum_ = 0;
  std::vector<std::uint8_t> buf_;                               // records
  std::vector<std::pair<std::uint64_t, std::uint64_t>> spans_;  // (code, record offset in buf_)
  std::unordered_map<std::uint64_t, Open> files_;
  bool done_ = false;
};

// The end of a plan's triangle files, for every planner: writes `<dir>/<stem>.scene.svot` from
// `scene` (its parts, materials, textures) and `info` atomically, records its checksum in
// `writer` and finishes it. *scene_file: the scene file's name. On failure neither the scene file
// nor a triangle file is left.
Error finishBrickTriangleFiles(BrickTriangleWriter* writer, const Scene& scene, const BrickSceneInfo& info,
                               const std::string& dir, const std::string& stem, const BrickPlan& plan,
                               std::vector<std::string>* names, std::string* scene_file);

// planBricks + the triangle files for a scene in memory (every format): the files of `plan`
// (which planBricks/chooseBrickLevel made from `scene`) and the scene file
// `<dir>/<stem>.scene.svot`. *scene_file and *names: the names written.
Error writeBrickTriangleFiles(const Scene& scene, const BrickPlan& plan, const BrickSceneInfo& info,
                              const std::string& dir, const std::string& stem, std::string* scene_file,
                              std::vector<std::string>* names, std::size_t buffer_bytes = std::size_t{64} << 20);

// What a brick job checks its triangle file against (the manifest's values).
struct BrickTriangleExpect {
  std::uint64_t key = 0;
  std::uint32_t index = 0;
  std::uint32_t level = 0;
  std::uint64_t code = 0;
  std::uint64_t triangles = 0;  // the manifest's count for the brick
};
// The Scene of one brick: the scene file's materials, textures and parts (only those with a
// triangle in the brick, in order, each holding its triangles' vertices unshared) and the
// triangles of the brick file, with whole_scene_triangles/whole_scene_degenerate set. Validates
// before use: magics, versions, checksums, every count against the bytes left, indices ascending,
// parts, materials and textures in range, finite values, the key, index, level, code and count
// against `expect`, the scene file's checksum. InvalidInput with the reason (no file name: the
// caller names the file), prefixed "scene file: " or "triangle file: ".
Error loadBrickScene(const std::uint8_t* scene_file, std::size_t scene_size, const std::uint8_t* tri_file,
                     std::size_t tri_size, const BrickTriangleExpect& expect, Scene* out);

// The streaming plan of a PLY file (binary or ASCII, what scripts/make-terrain writes): open()
// reads the header and the vertices into memory (positions, and normals and colours where the
// file has them) and streams the faces once from the mapped file (counts, area, bounds); plan()
// and write() stream them again per call, never holding them (the mapping's pages are released
// as they are read). The scene it describes is exactly the one importScene gives in everything
// the plan and the bricks depend on (the same triangles in the same order, bounds, colours,
// normals, degenerate triangles dropped; svo/bake/import.h's rules and messages).
class PlyBrickPlanner {
 public:
  PlyBrickPlanner();
  ~PlyBrickPlanner();
  PlyBrickPlanner(const PlyBrickPlanner&) = delete;
  PlyBrickPlanner& operator=(const PlyBrickPlanner&) = delete;
  // The import's errors (IoError, InvalidInput, OverBudget, Cancelled), with the file named.
  Error open(const std::string& path, Progress* progress);
  // The scene without triangles: stats, warnings, bounds, up axis, one empty part (metadata).
  const Scene& summary() const;
  // planBake's plan of the scene importScene would give (the voxel budget checked, not memory).
  Error wholePlan(const BakeOptions& options, BakePlan* plan) const;
  // planBricks (`level` >= 0) or chooseBrickLevel (level < 0, options.max_memory) on the file;
  // the estimates assume the vertex array (not the Scene) in the plan step.
  Error plan(const BakeOptions& options, int level, BrickPlan* plan, Progress* progress);
  // writeBrickTriangleFiles for `plan` (made by plan()).
  Error write(const BrickPlan& plan, const BrickSceneInfo& info, const std::string& dir, const std::string& stem,
              std::string* scene_file, std::vector<std::string>* names, Progress* progress,
              std::size_t buffer_bytes = std::size_t{64} << 20);
  // Frees the vertices and the mapping (summary() stays); plan() and write() need open() again.
  void close();

 private:
  struct Impl;
  Impl* impl_;
};

// ---- The one-process bricked bake (svo-bake --max-memory, --resume) ----------------------------
// Where its triangles come from: a Scene in memory (every format; emptied once the triangle files
// are written) or a PLY streamed from disk (PlyBrickPlanner, opened and planned; closed once the
// triangle files are written). Exactly one of the two.
struct BrickedBakeSource {
  Scene* scene = nullptr;
  PlyBrickPlanner* ply = nullptr;
};

struct BrickedBakeSettings {
  // The .svo: its temporary is staged beside it, and without resume_dir so is the brick directory
  // (".<output name>.bricks.<pid>.XXXXXX", on the output's file system: a tmpfs would count as
  // memory), removed with everything in it when the bake ends, on success and on any failure or
  // cancellation; directories of such bakes whose pid no longer runs are removed first.
  std::string output;
  // Non-empty: the bricks and the triangle files go to this directory, named after `key`, and stay
  // after a failure or a cancellation; a valid brick file of this key there is reused, and so are
  // the triangle files when every one is complete and of this plan. On success the triangle files
  // are removed (the brick files stay).
  std::string resume_dir;
  std::uint64_t key = 0;  // the plan key (names and checks the files); any value without resume_dir
  // One line per brick ("brick i/n (code c, t triangles)") and the reuse summary; may be empty.
  std::function<void(const std::string&)> info;
  // The early refusal's limit (MergeSpec::max_nodes_per_level): the format's; tests lower it.
  std::uint64_t max_nodes_per_level = format::kMaxNodesPerLevel;
};

// The bricked bake of `plan` in this process, its memory bounded by one brick's (plan.estimated_
// peak_bytes): the plan's triangle files written from `source` into the brick directory (the
// source then freed), every brick in order baked from its own triangle file alone (read, baked,
// serialized to its brick file and freed, then indexed), then the streaming merge from the brick
// files into a temporary beside settings.output, handed to `staged` (the caller commits it). The
// bytes are bake()'s for any options.threads. Cancellation (progress) is polled between bricks and
// within each; a level over max_nodes_per_level stops the bake at the brick that passes it
// (OverBudget, "after brick i of n: level L has N nodes, more than the format's M per level").
// No output is left by a failure. *stats: the merge's counters, stats->plan = plan.bake.
Error bakeBrickedInProcess(const BakeOptions& options, const BrickPlan& plan, BrickedBakeSource source,
                           const BrickedBakeSettings& settings, format::StagedFiles* staged, BakeStats* stats,
                           std::uint64_t* file_bytes, std::vector<format::SectionEntry>* sections, Progress* progress);

}  // namespace svo::bake
