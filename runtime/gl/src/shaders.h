// GLSL 4.50 sources of the OpenGL backend, embedded as C++ raw strings. Every program is
// kCommon followed by its stage source. The shaders mirror cpu_renderer.cpp operation for
// operation (box fractions, slab parameters, attribute interpolation, sRGB tables, rounding)
// so that the GL images match the CPU's; docs/GL.md lists where they can still differ.
#pragma once

namespace svo::runtime::gl::shaders {

// Uniform block, storage buffers and the node-access, shading and ray helpers.
inline constexpr const char* kCommon = R"GLSL(
#version 450 core
layout(std140, binding = 0) uniform FrameU {
  vec4 uEye; vec4 uForward; vec4 uRight; vec4 uUp;
  vec4 uLight;    // xyz: unit vector toward the light (shading.h's lightDirection)
  vec4 uGridMin;  // xyz: grid minimum; w: leaf voxel size
  vec4 uGridMax;
  vec4 uCam;      // x tan(fov/2), y aspect, z weight w, w redundant scale s
  vec4 uDepth;    // x code near, y code 1/(far-near), z test near, w test 1/(far-near)
  vec4 uShade;    // x ambient, y diffuse, z 2 tan(fov/2) / H (pixel footprint per depth)
  uvec4 uSize;    // x W, y H, z drawn level, w the file's finest level (cell edges)
  uvec4 uMode;    // x transition, y center, z atomic minimum on, w across-fade shape (fracFor)
  uvec4 uExtra;   // x background sRGB8 packed r | g << 8 | b << 16, y count voxels, z two-sided
  ivec4 uRect;    // approximate node: x0, y0 (image pixels, rows top first), width, height
  vec4 uBoxMin; vec4 uBoxMax;
  vec4 uClipMin; vec4 uClipMax;  // rays are clipped to this box (cpu_renderer's clip box)
  vec4 uPixRect;  // x0, x1, y0, y1: pixels outside (clip box's projection) are not traced
  mat4 uViewProj;
  // The general camera (camera.h) and the scene renderer; GlRenderer's classic camera leaves
  // them at: depth row (forward, 1), no shift or jitter, range [0, inf), flags 0.
  vec4 uDepthRow;  // xyz: covector of the view depth, t = dot(xyz, p - eye); w: its length
  vec4 uProj;      // x shift_x, y shift_y (view-plane units), z jitter_x, w jitter_y (pixels)
  vec4 uRange;     // x near, y far (rays hit t in [near, far]); z, w window-depth scale, offset
  vec4 uWin;       // x proj_zz, y proj_zw (window depth), z 1: image rows run up the framebuffer
  uvec4 uFlags;    // x orthographic, y world normals, z, w viewport origin (window pixels)
  mat4 uNormalMat; // world normal = normalize(mat3(uNormalMat) * object normal) when uFlags.y
};

struct LevelInfo {
  uint maskOff;    // bytes into bMasks
  uint rankOff;    // words into bRanks
  uint colorOff;   // bytes into bColors
  uint normalOff;  // bytes into bNormals
  uint fadeOff;    // bytes into bFade; kFadeFromMasks: none stored (format 1.2), the mask rule
  uint coordOff;   // words into bCoords
  uint nodeCount;
  uint redundantCount;
  uint idBase;     // node id of the level's node 0 (format::NodeIds::base)
};
layout(std430, binding = 0) readonly buffer BMasks { uint bMasks[]; };
layout(std430, binding = 1) readonly buffer BRanks { uint bRanks[]; };
layout(std430, binding = 2) readonly buffer BColors { uint bColors[]; };
layout(std430, binding = 3) readonly buffer BNormals { uint bNormals[]; };
layout(std430, binding = 4) readonly buffer BFade { uint bFade[]; };
layout(std430, binding = 5) readonly buffer BLevels { LevelInfo bLevel[]; };
layout(std430, binding = 6) readonly buffer BLut { float bDecode[4097]; float bEncode[4097]; };
layout(std430, binding = 7) readonly buffer BDirs { vec4 bDir[]; };  // [slot * 15 + index]
layout(std430, binding = 8) readonly buffer BCoords { uint bCoords[]; };
layout(std430, binding = 9) coherent buffer BCounters {
  uint cMinDepth; uint cMinId; uint cCovered; uint cVoxels;
  uint cVisitedLo; uint cVisitedHi; uint cFill; uint cPad;
};
layout(std430, binding = 10) coherent buffer BSeen { uint bSeen[]; };

const float kBig = 3.0e38;

uint maskAt(uint level, uint i) {
  uint o = bLevel[level].maskOff + i;
  return (bMasks[o >> 2] >> ((o & 3u) * 8u)) & 0xFFu;
}
// Children of the nodes before node i of `level` (format.h's rank rule).
uint childrenBefore(uint level, uint i) {
  uint block = i >> 3;
  uint within = i & 7u;
  uint r = bRanks[bLevel[level].rankOff + block];
  if (within != 0u) {
    uint w = (bLevel[level].maskOff >> 2) + block * 2u;  // level offsets are 16-byte aligned
    uint w0 = bMasks[w];
    if (within < 4u) {
      r += uint(bitCount(w0 & ((1u << (8u * within)) - 1u)));
    } else {
      r += uint(bitCount(w0));
      if (within > 4u) r += uint(bitCount(bMasks[w + 1u] & ((1u << (8u * (within - 4u))) - 1u)));
    }
  }
  return r;
}
// Clamped to the next level's nodes: a corrupt mask can never index outside the buffers.
uint childIndex(uint level, uint i, uint slot, uint mask) {
  uint c = childrenBefore(level, i) + uint(bitCount(mask & ((1u << slot) - 1u)));
  return min(c, max(bLevel[level + 1u].nodeCount, 1u) - 1u);
}
// format.h maskFadeIndex without its table: the first sibling slot ^ 1, 2, 4, 3, 5, 6, 7 set in
// the mask. The swaps move bit (j ^ slot) of the mask to bit j; v's bit k is then candidate k's.
uint maskFadeIndex(uint mask, uint slot) {
  uint m = mask;
  if ((slot & 1u) != 0u) m = ((m & 0x55u) << 1) | ((m >> 1) & 0x55u);
  if ((slot & 2u) != 0u) m = ((m & 0x33u) << 2) | ((m >> 2) & 0x33u);
  if ((slot & 4u) != 0u) m = ((m & 0x0Fu) << 4) | ((m >> 4) & 0x0Fu);
  uint v = ((m >> 1) & 3u) | ((m >> 2) & 4u) | (m & 8u) | ((m >> 1) & 0x70u);
  return v != 0u ? uint(findLSB(v)) : 14u;
}
const uint kFadeFromMasks = 0xFFFFFFFFu;  // gl_common.h kFadeOffFromMasks
uint fadeIndexAt(uint level, uint i, uint slot, uint mask) {
  uint rc = bLevel[level].redundantCount;
  if (rc == 0u) return 14u;
  if (bLevel[level].fadeOff == kFadeFromMasks) return maskFadeIndex(mask, slot);
  uint k = 8u * i - childrenBefore(level, i) + uint(bitCount(~mask & ((1u << slot) - 1u)));
  k = min(k, rc - 1u);
  uint o = bLevel[level].fadeOff + (k >> 1);
  uint b = (bFade[o >> 2] >> ((o & 3u) * 8u)) & 0xFFu;
  return min((b >> (4u * (k & 1u))) & 0xFu, 14u);
}
uint colorByte(uint o) { return (bColors[o >> 2] >> ((o & 3u) * 8u)) & 0xFFu; }
vec3 colorAt(uint level, uint i) {
  uint o = bLevel[level].colorOff + 3u * i;
  return vec3(float(colorByte(o)), float(colorByte(o + 1u)), float(colorByte(o + 2u))) * (1.0 / 255.0);
}
// format.cpp's decodeNormalOct16, operation for operation.
vec3 normalAt(uint level, uint i) {
  uint o = bLevel[level].normalOff + 2u * i;  // even, so both bytes are in one word
  uint p = (bNormals[o >> 2] >> ((o & 3u) * 8u)) & 0xFFFFu;
  precise float u = float(min(p & 0xFFu, 254u)) / 254.0 * 2.0 - 1.0;
  precise float v = float(min(p >> 8, 254u)) / 254.0 * 2.0 - 1.0;
  precise float z = 1.0 - abs(u) - abs(v);
  if (z < 0.0) {
    float ou = u, ov = v;
    u = (1.0 - abs(ov)) * (ou >= 0.0 ? 1.0 : -1.0);
    v = (1.0 - abs(ou)) * (ov >= 0.0 ? 1.0 : -1.0);
  }
  precise float len = sqrt(u * u + v * v + z * z);
  return vec3(u / len, v / len, z / len);
}
vec3 normalizeOr(vec3 v, vec3 fallback) {
  precise float l2 = dot(v, v);
  if (!(l2 > 1e-20)) return fallback;
  return v / sqrt(l2);
}
// format::NodeIds::id: 1 + the nodes of the levels above + index.
uint nodeId(uint level, uint index) { return bLevel[level].idBase + index; }
// The integer cell of node i of `level` (the raster pipeline's coordinates, bCoords: uploaded
// with them only).
uvec3 coordAt(uint level, uint i) {
  uint o = bLevel[level].coordOff;
  if (level <= 10u) {
    uint v = bCoords[o + i];
    return uvec3(v & 1023u, (v >> 10) & 1023u, v >> 20);
  }
  uint a = bCoords[o + 2u * i], b = bCoords[o + 2u * i + 1u];
  return uvec3(a & 0xFFFFu, a >> 16, b & 0xFFFFu);
}

float lutDecode(float x) {
  x = min(max(x, 0.0), 1.0) * 4096.0;
  int i = min(int(x), 4095);
  precise float f = x - float(i);
  return bDecode[i] + (bDecode[i + 1] - bDecode[i]) * f;
}
float lutEncode(float x) {
  x = min(max(x, 0.0), 1.0) * 4096.0;
  int i = min(int(x), 4095);
  precise float f = x - float(i);
  return bEncode[i] + (bEncode[i + 1] - bEncode[i]) * f;
}
// std::round(clamp(v) * 255): halves away from zero.
uint toByte(float v) {
  float x = min(max(v, 0.0), 1.0) * 255.0;
  float r = floor(x);
  if (x - r >= 0.5) r += 1.0;
  return uint(r);
}
// shading.h's faceViewer (the two-sided rule, on when uExtra.z != 0), Shader::light and
// Shader::shadeLit.
vec3 faceViewer(vec3 n, vec3 d) {
  precise float nd = n.x * d.x + n.y * d.y + n.z * d.z;
  return (uExtra.z != 0u && nd > 0.0) ? -n : n;
}
// A scene instance (uFlags.y) is lit in world space: the two-sided rule is decided in object
// space (the sign of n.d is the same for the world normal M^-T n and direction M d), then the
// normal goes to world space by the inverse transpose and is renormalised.
float lightOf(vec3 n, vec3 d) {
  vec3 f = faceViewer(n, d);
  if (uFlags.y != 0u) f = normalizeOr(mat3(uNormalMat) * f, f);
  precise float lambert = max(0.0, dot(f, uLight.xyz));
  precise float k = uShade.x + uShade.y * lambert;
  return k;
}
uvec3 shade(vec3 c, float k) {
  return uvec3(toByte(lutEncode(lutDecode(c.r) * k)), toByte(lutEncode(lutDecode(c.g) * k)),
               toByte(lutEncode(lutDecode(c.b) * k)));
}
// camera.h's primary ray of pixel (x, y), rows top first, in camera.h's general form
// (shift, jitter, orthographic); forward component 1, so t is the view depth.
vec2 viewPlane(int x, int y) {
  precise float sx = ((float(x) + 0.5 + uProj.z) / float(uSize.x) * 2.0 - 1.0) * uCam.x * uCam.y + uProj.x;
  precise float sy = (1.0 - (float(y) + 0.5 + uProj.w) / float(uSize.y) * 2.0) * uCam.x + uProj.y;
  return vec2(sx, sy);
}
vec3 rayDir(int x, int y) {
  if (uFlags.x != 0u) return uForward.xyz;
  vec2 s = viewPlane(x, y);
  precise vec3 d = uForward.xyz + s.x * uRight.xyz + s.y * uUp.xyz;
  return d;
}
vec3 rayOrigin(int x, int y) {
  if (uFlags.x == 0u) return uEye.xyz;
  vec2 s = viewPlane(x, y);
  precise vec3 o = uEye.xyz + s.x * uRight.xyz + s.y * uUp.xyz;
  return o;
}
uint depthCode(float t) {
  precise float u = (t - uDepth.x) * uDepth.y;
  u = min(max(u, 0.0), 1.0);
  return uint(u * 4294967040.0);
}
// renderer.h's redundant-box fractions of its cell along one axis (cpu_renderer's fractionsFor):
// across = 0 about the centre (Uniform), 1 full extent (AlongFade), 2 toward the parent's centre
// (Clustered); `high` the slot's half of its parent along the axis.
void fracFor(float c, float s, uint across, bool high, out float lo, out float hi) {
  if (c > 0.5) { lo = 1.0 - s; hi = 1.0; }
  else if (c < -0.5) { lo = 0.0; hi = s; }
  else if (across == 1u) { lo = 0.0; hi = 1.0; }
  else if (across == 2u) { lo = high ? 0.0 : 1.0 - s; hi = high ? s : 1.0; }
  else { lo = 0.5 - 0.5 * s; hi = 0.5 + 0.5 * s; }
}
// Fraction box [lo, hi] per axis of the redundant node in `slot` with fade index `fi`, shrunk
// to scale s (redundantFractions: the frame's uCam.w; node granularity passes the node's own).
void redundantFractionsS(uint slot, uint fi, float s, out vec3 lo, out vec3 hi) {
  vec4 d = bDir[slot * 15u + fi];
  uint across = (d.x != 0.0 || d.y != 0.0 || d.z != 0.0) ? uMode.w : 0u;
  fracFor(d.x, s, across, (slot & 1u) != 0u, lo.x, hi.x);
  fracFor(d.y, s, across, (slot & 2u) != 0u, lo.y, hi.y);
  fracFor(d.z, s, across, (slot & 4u) != 0u, lo.z, hi.z);
}
void redundantFractions(uint slot, uint fi, out vec3 lo, out vec3 hi) { redundantFractionsS(slot, fi, uCam.w, lo, hi); }
// Surface attributes of what a box shows. The light it receives depends on the ray (the
// two-sided rule), so Surf keeps the renormalised normals and surfLight computes the factor.
// n0: the parent's normal, n1 the node's; lerp: a real child mid-transition, whose factor is
// the parent's and its own interpolated by w (renderer.h), else n1's factor alone. w: the
// transition weight (the frame's uCam.z, or under node granularity the parent node's own).
struct Surf { vec3 color; vec3 n0; vec3 n1; bool lerp; float w; uint id; };
Surf realChildSurfW(uint level, uint parent, uint ci, bool transition, float w) {
  Surf s;
  vec3 cc = colorAt(level + 1u, ci);
  vec3 cn = normalAt(level + 1u, ci);
  s.n1 = normalizeOr(cn, cn);
  s.w = w;
  if (transition) {
    vec3 pc = colorAt(level, parent);
    vec3 pn = normalAt(level, parent);
    precise vec3 col = pc + (cc - pc) * w;
    s.color = col;
    s.n0 = normalizeOr(pn, pn);
    s.lerp = true;
  } else {
    s.color = cc;
    s.n0 = s.n1;
    s.lerp = false;
  }
  s.id = nodeId(level + 1u, ci);
  return s;
}
Surf realChildSurf(uint level, uint parent, uint ci, bool transition) {
  return realChildSurfW(level, parent, ci, transition, uCam.z);
}
Surf nodeSurf(uint level, uint i) {
  Surf s;
  s.color = colorAt(level, i);
  vec3 n = normalAt(level, i);
  s.n1 = normalizeOr(n, level == 0u ? vec3(0.0, 0.0, 1.0) : n);
  s.n0 = s.n1;
  s.lerp = false;
  s.w = 0.0;
  s.id = nodeId(level, i);
  return s;
}
// ambient + diffuse * Lambert of the surface seen along the ray direction d, the two factors
// interpolated by w when lerp.
float surfLightW(vec3 n0, vec3 n1, bool lerp, float w, vec3 d) {
  if (lerp) {
    // The light each normal receives is interpolated, not the normal (renderer.h).
    precise float k0 = lightOf(n0, d);
    precise float k1 = lightOf(n1, d);
    precise float k = k0 + (k1 - k0) * w;
    return k;
  }
  return lightOf(n1, d);
}
float surfLight(vec3 n0, vec3 n1, bool lerp, vec3 d) { return surfLightW(n0, n1, lerp, uCam.z, d); }
)GLSL";

// Node granularity (RenderOptions::node_lod; renderer.h NodeLod, docs/GL.md "Node
// granularity"), for the ray caster and the tile beam: cpu_trace.cpp's nodeDrawState. Every
// program that includes kNodeLod gets kNodeLodOn before it in its node variant (kNodeLod true:
// the walk gives every node its own DrawState) and not in its object variant (kNodeLod false:
// the compiler drops those branches, and the walk is the object-granular one unchanged). The
// per-level thresholds are cpu_trace.cpp initNodeLod's, computed on the CPU in double and
// uploaded as floats (gl_renderer.cpp fillNodeUniforms); the nearest-point distance is the same
// float expression; lambda itself is computed here in float (the CPU's is double), so the
// weight of a node that is drawn can differ from the CPU's by a few float ulps of |log2 d|
// (docs/GL.md says how much that moves a pixel).
inline constexpr const char* kNodeLodOn = "#define SVO_NODE_LOD 1\n";
inline constexpr const char* kNodeLod = R"GLSL(
#ifdef SVO_NODE_LOD
const bool kNodeLod = true;
#else
const bool kNodeLod = false;
#endif
layout(std140, binding = 1) uniform NodeU {
  uvec4 uNode;      // x form (0 log2, 1 linear, 2 constant), y bit l: always[l], z level count,
                    // w transition (0 paper, 1 center, 2 discrete)
  uvec4 uNodeOpt;   // x shrink curve (1 linear), y rounding (1 nearest; the thresholds hold it)
  vec4 uNodeEye;    // xyz: the eye in the object's space minus the grid minimum (NodeCx::eye)
  vec4 uNodeFn;     // x floor(a), y a - floor(a) (below 1), z b: lambda(d) = x + (y - g(d))
  vec4 uNodeCell[17];  // xyz: level l's cell edges (NodeCx::cell), w: near2[l]
};
// How a node's children are drawn (cpu_trace.h DrawState; the scale is shrinkScale(w), taken
// where a redundant box needs it).
struct DrawState { bool drawn; bool transition; float w; };
float nodeShrink(float w) {
  if (!(w > 0.0)) return 1.0;
  if (w >= 1.0) return 0.0;
  return uNodeOpt.x != 0u ? 1.0 - w : sqrt(1.0 - w);
}
// The node of `level` at integer cell coordinates c: descended (drawn false) when its cell's
// nearest point is within near2 of the eye, else its children drawn with the split of its own
// lambda, clamped so that it is never coarser than level + 1 (cpu_trace.cpp nodeDrawState).
DrawState nodeDrawState(uint level, uvec3 c) {
  DrawState ds;
  ds.drawn = false;
  ds.transition = false;
  ds.w = 0.0;
  uint finest = uNode.z - 1u;
  bool last = level + 1u >= finest;  // its children are the finest level
  bool always = ((uNode.y >> level) & 1u) != 0u;
  precise float d2 = 0.0;
  if (!always) {
    vec3 cell = uNodeCell[level].xyz;
    for (int a = 0; a < 3; ++a) {
      precise float lo = float(c[a]) * cell[a];
      precise float hi = lo + cell[a];
      float e = uNodeEye[a];
      precise float g = e < lo ? lo - e : (e > hi ? e - hi : 0.0);
      d2 += g * g;
    }
  }
  if (always || d2 <= uNodeCell[level].w) {
    ds.drawn = last;  // descended, or at the level above the finest the finest without transition
    return ds;
  }
  ds.drawn = true;
  if (uNode.w == 2u) return ds;  // discrete: the children as full cells, no weight
  // x = lambda - floor(a): the integer part of a is kept apart so that the weight of a
  // constant function is float(a - floor(a)) exactly, as the CPU's.
  float x = uNodeFn.y;
  if (uNode.x == 0u) {
    if (d2 > 0.0) {
      precise float v = uNodeFn.y - 0.5 * log2(d2);
      x = v;
    } else {
      x = uintBitsToFloat(0x7F800000u);  // the eye in the cell: +inf, the finest level
    }
  } else if (uNode.x == 1u) {
    precise float v = uNodeFn.y - uNodeFn.z * sqrt(d2);
    x = v;
  }
  // renderer.cpp's splitLod (paper and center) of lambda = floor(a) + x, clamped to 0..finest.
  const float below1 = uintBitsToFloat(0x3F7FFFFFu);  // std::nextafter(1.0f, 0.0f)
  uint drawnLevel;
  bool transition;
  float w;
  if (!(x > -uNodeFn.x)) {  // lambda <= 0
    drawnLevel = 1u;
    transition = true;
    w = 0.0;
  } else if (x >= float(finest) - uNodeFn.x) {  // lambda >= finest
    drawnLevel = finest;
    transition = false;
    w = 0.0;
  } else {
    float f = floor(x);
    drawnLevel = uint(int(uNodeFn.x) + int(f)) + 1u;
    transition = true;
    precise float r = x - f;
    w = min(r, below1);
  }
  ds.transition = true;
  if (drawnLevel == level + 1u) {
    ds.transition = transition;
    ds.w = w;
  } else if (drawnLevel < level + 1u) {
    ds.w = 0.0;  // entered below what its own lambda asks (a nearer ancestor committed to this level)
  } else {
    ds.w = below1;  // the threshold's rounding: lambda just reaches the next level
  }
  return ds;
}
// The distinct-box key of slot `slot` of node `idx` of `level` (FrameStats::voxels_drawn): one
// number per (parent, slot) over all levels, since under node granularity a frame draws boxes
// of several levels. 1 + 8 * (nodes above `level` + idx) + slot.
uint nodeBoxKey(uint level, uint idx, uint slot) {
  uint base = 0u;
  for (uint l = 0u; l < level; ++l) base += bLevel[l].nodeCount;
  return (base + idx) * 8u + slot + 1u;
}
)GLSL";

// Voxel shape: slabs (renderer.h VoxelShape; docs/GL.md "Voxel shape"), for the ray caster
// and the raster pipeline: cpu_trace.cpp's slabPlanes, clipSlab and clipRealChild, operation for
// operation. Every program that includes kSlab gets kSlabOn before it in its slab variant
// (kSlab true: binding 12 holds the slab buffer) and not in its cube variant (kSlab false: the
// compiler drops the branches, the buffer is not declared, the program is the one without
// slabs). The slab buffer (gl_common.cpp buildSlabs): words [0, 32) the 32 offsets and
// [32, 40) the 8 half thicknesses of format::decodeSlab (floats, decoded on the CPU), [40, 57)
// each level's cell edge (SvoObject::cellSize), [57, 74) each level's first byte, then the
// file's slab bytes, level by level, each level 16-byte aligned.
inline constexpr const char* kSlabOn = "#define SVO_SLAB 1\n";
inline constexpr const char* kSlab = R"GLSL(
#ifdef SVO_SLAB
const bool kSlab = true;
layout(std430, binding = 12) readonly buffer BSlabs { uint bSlabs[]; };
// Clamped to the level's nodes, as every index derived from file data.
uint slabByteAt(uint level, uint i) {
  uint o = bSlabs[57u + level] + min(i, max(bLevel[level].nodeCount, 1u) - 1u);
  return (bSlabs[o >> 2] >> ((o & 3u) * 8u)) & 0xFFu;
}
float cellEdgeAt(uint level) { return uintBitsToFloat(bSlabs[40u + level]); }
float slabOffsetOf(uint b) { return uintBitsToFloat(bSlabs[b >> 3]); }
float slabHalfOf(uint hq) { return uintBitsToFloat(bSlabs[32u + hq]); }
#else
const bool kSlab = false;
uint slabByteAt(uint level, uint i) { return 7u; }
float cellEdgeAt(uint level) { return 1.0; }
float slabOffsetOf(uint b) { return 0.0; }
float slabHalfOf(uint hq) { return 0.8660254; }
#endif
// A node's two planes in the grid frame (points measured from the grid minimum):
// lo <= dot(n, x) <= hi; full: the whole-cube byte (the pair at +-sqrt(3)/2 s about the centre).
struct SlabPl { vec3 n; float lo; float hi; bool full; };
SlabPl slabPlanes(uint level, uint i, uvec3 cell, vec3 n) {
  SlabPl p;
  uint b = slabByteAt(level, i);
  uint hq = b & 7u;
  p.full = hq == 7u;
  float off = p.full ? 0.0 : slabOffsetOf(b);
  float hf = slabHalfOf(hq);
  float s = cellEdgeAt(level);
  precise vec3 c = (vec3(cell) + 0.5) * s;
  precise float m = n.x * c.x + n.y * c.y + n.z * c.z;
  precise float lo = m + s * (off - hf);
  precise float hi = m + s * (off + hf);
  p.n = n;
  p.lo = lo;
  p.hi = hi;
  return p;
}
// Narrows [be, bx] to the ray parameters where og + t d lies between the planes; false when the
// ray runs parallel to them outside.
bool clipSlab(vec3 n, float lo, float hi, vec3 og, vec3 d, inout float be, inout float bx) {
  precise float a = n.x * d.x + n.y * d.y + n.z * d.z;
  precise float q = n.x * og.x + n.y * og.y + n.z * og.z;
  if (a > 0.0) {
    precise float e = (lo - q) / a;
    precise float x = (hi - q) / a;
    be = max(be, e);
    bx = min(bx, x);
  } else if (a < 0.0) {
    precise float e = (hi - q) / a;
    precise float x = (lo - q) / a;
    be = max(be, e);
    bx = min(bx, x);
  } else {
    return q >= lo && q <= hi;
  }
  return true;
}
// The planes that cut the real child ci in `slot` of node `parent` (cell pcell of `level`):
// the child's own, or mid-transition (trans) the blend of the parent's and the child's plane
// coefficients by w, both first restricted to the child's cell. False when nothing cuts (the child's whole cube, or both whole cubes).
bool childPlanes(uint level, uint parent, uvec3 pcell, uint ci, uint slot, bool trans, float w, out vec3 n,
                 out float lo, out float hi) {
  uvec3 cc = 2u * pcell + uvec3(slot & 1u, (slot >> 1) & 1u, (slot >> 2) & 1u);
  SlabPl c = slabPlanes(level + 1u, ci, cc, normalAt(level + 1u, ci));
  n = c.n;
  lo = c.lo;
  hi = c.hi;
  if (!trans) return !c.full;
  SlabPl p = slabPlanes(level, parent, pcell, normalAt(level, parent));
  if (p.full && c.full) return false;  // a convex blend of two planes that hold the cell holds it
  // Both pairs restricted to the child's cell first (cpu_trace.cpp clipRealChild): each offset
  // clamped to the cell's range along that normal, centre +- s/2 |n|_1.
  float s = cellEdgeAt(level + 1u);
  precise vec3 cen = (vec3(cc) + 0.5) * s;
  {
    precise float m = p.n.x * cen.x + p.n.y * cen.y + p.n.z * cen.z;
    precise float r = 0.5 * s * (abs(p.n.x) + abs(p.n.y) + abs(p.n.z));
    precise float a = m - r, b = m + r;
    p.lo = min(max(p.lo, a), b);
    p.hi = min(max(p.hi, a), b);
  }
  {
    precise float m = c.n.x * cen.x + c.n.y * cen.y + c.n.z * cen.z;
    precise float r = 0.5 * s * (abs(c.n.x) + abs(c.n.y) + abs(c.n.z));
    precise float a = m - r, b = m + r;
    c.lo = min(max(c.lo, a), b);
    c.hi = min(max(c.hi, a), b);
  }
  precise vec3 bn = p.n + (c.n - p.n) * w;
  precise float blo = p.lo + (c.lo - p.lo) * w;
  precise float bhi = p.hi + (c.hi - p.hi) * w;
  n = bn;
  lo = blo;
  hi = bhi;
  return true;
}
// cpu_trace.cpp fitToSlab, operation for operation: a redundant box's fractions (lo, hi) of
// child cell `slot` of node `parent` (cell pcell of `level`) moved into the extent its parent's
// slab takes in the cell along every axis the slab lies across (|n_a| > 0.98); false when the
// slab misses the cell. Left as they are for a whole-cube slab and for the whole cell (w = 0).
bool fitToSlab(uint level, uint parent, uvec3 pcell, uint slot, inout vec3 lo, inout vec3 hi) {
  SlabPl p = slabPlanes(level, parent, pcell, normalAt(level, parent));
  if (p.full || (lo == vec3(0.0) && hi == vec3(1.0))) return true;
  float s = cellEdgeAt(level + 1u);
  uvec3 cc = 2u * pcell + uvec3(slot & 1u, (slot >> 1) & 1u, (slot >> 2) & 1u);
  precise vec3 cmin = vec3(cc) * s;
  precise float ncl = p.n.x * cmin.x + p.n.y * cmin.y + p.n.z * cmin.z;
  precise float lu = (p.lo - ncl) / s;
  precise float hu = (p.hi - ncl) / s;
  for (int a = 0; a < 3; ++a) {
    float g0 = 0.0, g1 = 1.0;
    float na = p.n[a];
    if (abs(na) > 0.98) {
      float mn = 0.0, mx = 0.0;
      for (int b = 0; b < 3; ++b) {
        if (b == a) continue;
        if (p.n[b] < 0.0) mn += p.n[b];
        else mx += p.n[b];
      }
      precise float e0 = na > 0.0 ? (lu - mx) / na : (hu - mn) / na;
      precise float e1 = na > 0.0 ? (hu - mn) / na : (lu - mx) / na;
      g0 = max(0.0, e0);
      g1 = min(1.0, e1);
      if (!(g0 <= g1)) return false;
    }
    precise float l = g0 + (g1 - g0) * lo[a];
    precise float h = g0 + (g1 - g0) * hi[a];
    lo[a] = l;
    hi[a] = h;
  }
  return true;
}
// cpu_trace.cpp thinSlab, operation for operation: a redundant box's parent planes (n, slo,
// shi) that lie across no axis thinned about their mid-plane by the box's scale (its smallest
// extent of the fractions lo, hi, after fitToSlab); left as they are for the whole cell (w = 0).
void thinSlab(vec3 n, vec3 lo, vec3 hi, inout float slo, inout float shi) {
  if (lo == vec3(0.0) && hi == vec3(1.0)) return;
  if (abs(n.x) > 0.98 || abs(n.y) > 0.98 || abs(n.z) > 0.98) return;
  precise float k = hi.x - lo.x;
  precise float ky = hi.y - lo.y;
  precise float kz = hi.z - lo.z;
  k = min(k, ky);
  k = min(k, kz);
  precise float mid = 0.5 * (slo + shi);
  precise float h = 0.5 * (shi - slo) * k;
  precise float tl = mid - h;
  precise float th = mid + h;
  slo = tl;
  shi = th;
}
// A node's own planes (a redundant box is cut by its parent's, a drawn node by its own);
// false when its byte is the whole cube.
bool nodePlanes(uint level, uint i, uvec3 cell, out vec3 n, out float lo, out float hi) {
  SlabPl p = slabPlanes(level, i, cell, normalAt(level, i));
  n = p.n;
  lo = p.lo;
  hi = p.hi;
  return !p.full;
}
)GLSL";

// Compute ray tracer: cpu_renderer.cpp's trace() per pixel.
inline constexpr const char* kTraceCompute = R"GLSL(
layout(local_size_x = 8, local_size_y = 8) in;
layout(binding = 0, rgba8ui) writeonly uniform uimage2D iColor;
layout(binding = 1, r32f) writeonly uniform image2D iDepth;
layout(binding = 2, rg32ui) writeonly uniform uimage2D iDepthId;
layout(binding = 3, r32ui) writeonly uniform uimage2D iKey;
shared uint sVisited;
uint gVisited = 0u;  // cells tested by this invocation's ray
// The tile beam (kBeamCompute) when uExtra.w != 0: per 16 x 16 tile of the image (rows top
// first) the low bound of t, +inf where the tile sees nothing.
layout(std430, binding = 11) readonly buffer BBeam { float bBeamLo[]; };
float gCullLo = 0.0;  // cells the ray leaves before this are skipped

float lerpT(float c0, float c1, float f) { precise float r = c0 * (1.0 - f) + c1 * f; return r; }

// Revelles et al.'s first child: the halves the ray is already past on entering the node.
uint firstChild(vec3 t0, vec3 tm) {
  float te = max(max(t0.x, t0.y), t0.z);
  uint m = 0u;
  if (tm.x < te) m |= 1u;
  if (tm.y < te) m |= 2u;
  if (tm.z < te) m |= 4u;
  return m;
}

bool traceRay(vec3 o, vec3 d, out float tHit, out Surf surf, out uint key) {
  uint mirror = 0u;
  vec3 t0, t1;
  float tStart = max(0.0, gCullLo), tEnd = uintBitsToFloat(0x7F800000u);
  for (int a = 0; a < 3; ++a) {
    float da = d[a];
    if (abs(da) < 1e-20) da = 1e-20;
    precise float inv = 1.0 / da;
    precise float p0 = (uGridMin[a] - o[a]) * inv;
    precise float p1 = (uGridMax[a] - o[a]) * inv;
    precise float q0 = (uClipMin[a] - o[a]) * inv;
    precise float q1 = (uClipMax[a] - o[a]) * inv;
    if (da < 0.0) {
      mirror |= 1u << uint(a);
      t0[a] = p1; t1[a] = p0;
      tStart = max(tStart, q1); tEnd = min(tEnd, q0);
    } else {
      t0[a] = p0; t1[a] = p1;
      tStart = max(tStart, q0); tEnd = min(tEnd, q1);
    }
  }
  gVisited += 1u;
  if (!(tStart < tEnd)) return false;
  float te = max(max(t0.x, t0.y), t0.z);
  float tx = min(min(t1.x, t1.y), t1.z);
  if (!(te < tx && tx > tStart && te < tEnd)) return false;
  precise vec3 og = o - uGridMin.xyz;  // the slabs' frame (kSlab)
  uint drawn = uSize.z;
  if (drawn == 0u) {
    float be = te;
    if (kSlab) {
      vec3 sn;
      float slo, shi, bx = tx;
      if (nodePlanes(0u, 0u, uvec3(0u), sn, slo, shi) &&
          (!clipSlab(sn, slo, shi, og, d, be, bx) || !(be < bx && bx > tStart && be < tEnd)))
        return false;
    }
    tHit = max(be, 0.0);
    surf = nodeSurf(0u, 0u);
    key = 1u;
    return true;
  }
  bool transition = uMode.x != 0u;
  uint last = drawn - 1u;
  uint sIdx[17];
  uint sNext[17];
  uint sMask[17];
  vec3 sT0[17];
  vec3 sTm[17];
  vec3 sT1[17];
  // Node granularity (kNodeLod): each node's DrawState (flags: 1 drawn, 2 transition; its
  // weight).
  uint sDraw[17];
  float sW[17];
  int depth = 0;
  // Hits leave the loop by break, not return.
  bool found = false;
  sIdx[0] = 0u; sMask[0] = maskAt(0u, 0u); sT0[0] = t0; sT1[0] = t1;
  { precise vec3 tm = 0.5 * (t0 + t1); sTm[0] = tm; sNext[0] = firstChild(t0, tm); }
  // The integer cell of the node at `depth` (kNodeLod, kSlab): a node's cell is its parent's
  // times two plus the slot's bits, so one value follows the walk (doubled on descent, halved
  // on a pop) instead of a per-depth array.
  uvec3 cell = uvec3(0u);
  if (kNodeLod) {
    DrawState ds = nodeDrawState(0u, uvec3(0u));
    sDraw[0] = (ds.drawn ? 1u : 0u) | (ds.transition ? 2u : 0u);
    sW[0] = ds.w;
  }
  while (depth >= 0) {
    uint m = sNext[depth];
    if (m == 8u) { --depth; if (kNodeLod || kSlab) cell >>= 1u; continue; }
    bvec3 upper = bvec3((m & 1u) != 0u, (m & 2u) != 0u, (m & 4u) != 0u);
    vec3 tm = sTm[depth];
    vec3 c0 = mix(sT0[depth], tm, upper);
    vec3 c1 = mix(tm, sT1[depth], upper);
    // Next child along the ray: cross the plane the ray leaves this child through.
    {
      uint exitBit = 1u;
      float ex = c1.x;
      if (c1.y < ex) { ex = c1.y; exitBit = 2u; }
      if (c1.z < ex) exitBit = 4u;
      sNext[depth] = (m & exitBit) != 0u ? 8u : (m | exitBit);
    }
    uint slot = m ^ mirror;
    uint level = uint(depth);
    uint idx = sIdx[depth];
    uint mask = sMask[depth];
    bool real = ((mask >> slot) & 1u) != 0u;
    // Whether this node's children are the drawn boxes, with a transition, at weight w: the
    // frame's (object granularity) or the node's own.
    bool drawnHere = level == last;
    bool trans = transition;
    float w = uCam.z;
    if (kNodeLod) {
      drawnHere = (sDraw[depth] & 1u) != 0u;
      trans = (sDraw[depth] & 2u) != 0u;
      w = sW[depth];
    }
    if (!real && !(drawnHere && trans)) continue;
    float ce = max(max(c0.x, c0.y), c0.z);
    float cx = min(min(c1.x, c1.y), c1.z);
    gVisited += 1u;
    if (!(ce < cx && cx > tStart && ce < tEnd)) continue;
    if (drawnHere) {
      if (real) {
        uint ci = childIndex(level, idx, slot, mask);
        float be = ce;
        if (kSlab) {
          vec3 sn;
          float slo, shi, bx = cx;
          if (childPlanes(level, idx, cell, ci, slot, trans, w, sn, slo, shi) &&
              (!clipSlab(sn, slo, shi, og, d, be, bx) || !(be < bx && bx > tStart && be < tEnd)))
            continue;  // the ray misses the slab in this cell: on to the next one
        }
        tHit = max(be, 0.0);
        surf = realChildSurfW(level, idx, ci, trans, w);
        key = kNodeLod ? nodeBoxKey(level, idx, slot) : (transition ? idx * 8u + slot + 1u : ci + 1u);
        found = true;
        break;
      }
      uint fi = uMode.y != 0u ? 14u : fadeIndexAt(level, idx, slot, mask);
      vec3 lo, hi;
      redundantFractionsS(slot, fi, kNodeLod ? nodeShrink(w) : uCam.w, lo, hi);
      if (kSlab && !fitToSlab(level, idx, cell, slot, lo, hi)) continue;
      float be = -kBig, bx = kBig;
      for (int a = 0; a < 3; ++a) {
        float l = lo[a], h = hi[a];
        if (((mirror >> uint(a)) & 1u) != 0u) { float l2 = 1.0 - h; h = 1.0 - l; l = l2; }
        be = max(be, lerpT(c0[a], c1[a], l));
        bx = min(bx, lerpT(c0[a], c1[a], h));
      }
      if (!(be < bx && bx > tStart && be < tEnd)) continue;
      if (kSlab) {  // cut by its parent's slab
        vec3 sn;
        float slo, shi;
        if (nodePlanes(level, idx, cell, sn, slo, shi)) {
          thinSlab(sn, lo, hi, slo, shi);
          if (!clipSlab(sn, slo, shi, og, d, be, bx) || !(be < bx && bx > tStart && be < tEnd)) continue;
        }
      }
      tHit = max(be, 0.0);
      surf = nodeSurf(level, idx);
      key = kNodeLod ? nodeBoxKey(level, idx, slot) : idx * 8u + slot + 1u;
      found = true;
      break;
    }
    uint ci = childIndex(level, idx, slot, mask);
    sIdx[depth + 1] = ci;
    sMask[depth + 1] = maskAt(level + 1u, ci);
    sT0[depth + 1] = c0;
    sT1[depth + 1] = c1;
    { precise vec3 ctm = 0.5 * (c0 + c1); sTm[depth + 1] = ctm; sNext[depth + 1] = firstChild(c0, ctm); }
    if (kNodeLod || kSlab) cell = 2u * cell + uvec3(slot & 1u, (slot >> 1) & 1u, (slot >> 2) & 1u);
    if (kNodeLod) {
      DrawState ds = nodeDrawState(level + 1u, cell);
      sDraw[depth + 1] = (ds.drawn ? 1u : 0u) | (ds.transition ? 2u : 0u);
      sW[depth + 1] = ds.w;
    }
    ++depth;
  }
  return found;
}

void main() {
  if (gl_LocalInvocationIndex == 0u) sVisited = 0u;
  barrier();
  ivec2 texel = ivec2(gl_GlobalInvocationID.xy);
  if (texel.x < int(uSize.x) && texel.y < int(uSize.y)) {
    int y = int(uSize.y) - 1 - texel.y;
    float t;
    Surf s;
    uint key;
    float fx = float(texel.x), fy = float(y);
    bool inside = fx >= uPixRect.x && fx <= uPixRect.y && fy >= uPixRect.z && fy <= uPixRect.w;
    if (uExtra.w != 0u) {
      float lo = bBeamLo[(uint(y) >> 4) * ((uSize.x + 15u) >> 4) + (uint(texel.x) >> 4)];
      if (isinf(lo) && lo > 0.0) inside = false;  // the tile sees nothing
      else gCullLo = lo;
    }
    vec3 d = rayDir(texel.x, y);
    if (inside && traceRay(uEye.xyz, d, t, s, key)) {
      uint code = depthCode(t);
      imageStore(iColor, texel, uvec4(shade(s.color, surfLightW(s.n0, s.n1, s.lerp, s.w, d)), 255u));
      imageStore(iDepth, texel, vec4(t));
      imageStore(iDepthId, texel, uvec4(code, s.id, 0u, 0u));
      imageStore(iKey, texel, uvec4(key));
      if (uMode.z != 0u) atomicMin(cMinDepth, code);
    } else {
      uint bg = uExtra.x;
      imageStore(iColor, texel, uvec4(bg & 0xFFu, (bg >> 8) & 0xFFu, (bg >> 16) & 0xFFu, 255u));
      imageStore(iDepth, texel, vec4(uintBitsToFloat(0x7F800000u)));
      imageStore(iDepthId, texel, uvec4(0xFFFFFFFFu, 0u, 0u, 0u));
      imageStore(iKey, texel, uvec4(0u));
    }
  }
  atomicAdd(sVisited, gVisited);
  barrier();
  if (gl_LocalInvocationIndex == 0u) {
    uint v = sVisited;
    uint old = atomicAdd(cVisitedLo, v);
    if (old + v < old) atomicAdd(cVisitedHi, 1u);
  }
}
)GLSL";


// The tile beam (docs/RUNTIME.md "Tile beam"; cpu_beam.cpp, the same walk): one invocation per
// 16 x 16 tile of the image walks the tile's frustum through the octree front to back and
// writes the lowest t of the boxes of the level whose children are drawn (under node
// granularity: of the nodes whose DrawState is drawn) that the frustum may touch (less a
// rounding margin), or +inf when it touches none. The classic camera only (the GL object
// renderer's): planes through the eye.
inline constexpr const char* kBeamCompute = R"GLSL(
layout(local_size_x = 8, local_size_y = 8) in;
layout(std430, binding = 11) writeonly buffer BBeam { float bBeamLo[]; };
float viewX(float x) { return ((x + 0.5 + uProj.z) / float(uSize.x) * 2.0 - 1.0) * uCam.x * uCam.y + uProj.x; }
float viewY(float y) { return (1.0 - (y + 0.5 + uProj.w) / float(uSize.y) * 2.0) * uCam.x + uProj.y; }
void main() {
  uint tilesX = (uSize.x + 15u) >> 4, tilesY = (uSize.y + 15u) >> 4;
  uvec2 tile = gl_GlobalInvocationID.xy;
  if (tile.x >= tilesX || tile.y >= tilesY) return;
  uint slotOut = tile.y * tilesX + tile.x;
  const float inf = uintBitsToFloat(0x7F800000u);
  uint x0 = tile.x * 16u, y0 = tile.y * 16u;
  uint x1 = min(x0 + 16u, uSize.x), y1 = min(y0 + 16u, uSize.y);
  // Tiles wholly outside the clip box's projected rectangle see nothing.
  if (!(float(x1 - 1u) >= uPixRect.x && float(x0) <= uPixRect.y && float(y1 - 1u) >= uPixRect.z &&
        float(y0) <= uPixRect.w)) {
    bBeamLo[slotOut] = inf;
    return;
  }
  uint drawn = uSize.z;
  if (drawn == 0u) { bBeamLo[slotOut] = -inf; return; }
  uint target = drawn - 1u;
  mat3 R = transpose(inverse(mat3(uRight.xyz, uUp.xyz, uForward.xyz)));
  vec3 ru = R[0], rv = R[1], rt = R[2];
  float ua = viewX(float(x0) - 1.0), ub = viewX(float(x1));
  float va = viewY(float(y1)), vb = viewY(float(y0) - 1.0);
  vec3 n[4];
  n[0] = ru - ua * rt; n[1] = ub * rt - ru; n[2] = rv - va * rt; n[3] = vb * rt - rv;
  vec3 md = uForward.xyz + 0.5 * (ua + ub) * uRight.xyz + 0.5 * (va + vb) * uUp.xyz;
  uint mirror = (md.x < 0.0 ? 1u : 0u) | (md.y < 0.0 ? 2u : 0u) | (md.z < 0.0 ? 4u : 0u);
  vec3 gmin = uGridMin.xyz, extent = uGridMax.xyz - uGridMin.xyz;
  vec3 ag = abs(rt);
  float tPad = 1e-4 * dot(ag, extent);
  bool any = false;
  float lo = inf;
  uint sIdx[144], sLevel[144], sX[144], sY[144], sZ[144];
  int depth = 0;
  sIdx[0] = 0u; sLevel[0] = 0u; sX[0] = 0u; sY[0] = 0u; sZ[0] = 0u;
  depth = 1;
  while (depth > 0) {
    --depth;
    uint idx = sIdx[depth], level = sLevel[depth], ix = sX[depth], iy = sY[depth], iz = sZ[depth];
    float cell = 1.0 / float(1u << level);
    vec3 h = 0.5 * cell * extent;
    vec3 c = gmin + (vec3(float(ix), float(iy), float(iz)) + 0.5) * cell * extent - uEye.xyz;
    bool outside = false;
    for (int i = 0; i < 4 && !outside; ++i) {
      float sd = dot(n[i], c) + dot(abs(n[i]), h);
      float pad = 1e-5 * dot(abs(n[i]), abs(c) + h);
      outside = sd < -pad;
    }
    if (outside) continue;
    float tc = dot(rt, c), th = dot(ag, h);
    float blo = tc - th;
    float pad = tPad + 1e-4 * max(abs(blo), abs(tc + th));
    if (any && blo - 2.0 * pad >= lo) continue;
    // Under node granularity the walk stops at the nodes whose children are drawn (cpu_beam.cpp).
    bool leaf = kNodeLod ? nodeDrawState(level, uvec3(ix, iy, iz)).drawn : level == target;
    if (leaf) {
      lo = any ? min(lo, blo - pad) : blo - pad;
      any = true;
      continue;
    }
    uint mask = maskAt(level, idx);
    if (mask == 0u) continue;
    for (int k = 7; k >= 0; --k) {
      uint slot = uint(k) ^ mirror;
      if (((mask >> slot) & 1u) == 0u) continue;
      if (depth >= 144) break;
      sIdx[depth] = childIndex(level, idx, slot, mask);
      sLevel[depth] = level + 1u;
      sX[depth] = 2u * ix + (slot & 1u);
      sY[depth] = 2u * iy + ((slot >> 1) & 1u);
      sZ[depth] = 2u * iz + ((slot >> 2) & 1u);
      ++depth;
    }
  }
  bBeamLo[slotOut] = any ? lo : inf;
}
)GLSL";

// Node granularity in the raster pipeline (docs/GL.md "Node granularity"): the frame's box list
// for the node cut, built in three passes over the parent levels' nodes (levels 0 .. count - 2,
// numbered g = nodes above the node's level + its index), 256 per workgroup, then drawn by
// glDrawElementsIndirect. A node is in the cut when no ancestor's DrawState is drawn and its own
// is (the same per-node rule, nodeDrawState, as the compute ray caster and the CPU tracers); it
// draws its 8 slots in a transition, else its real children. The records' order is g's, then
// the slot's (exclusive sums, no atomic append): the same list every frame for the same view,
// and at a constant lambda function the object-granular instance order.
//   pass 0: per node its box count and DrawState (bCutState), per workgroup the sum (bCutGroups);
//   pass 1 (one workgroup): bCutGroups to exclusive offsets, the total into the draw command;
//   pass 2: per node its records at its workgroup's offset plus the counts before it.
// Includes kCommon, kNodeLodOn and kNodeLod.
inline constexpr const char* kNodeCutCompute = R"GLSL(
layout(local_size_x = 256) in;
layout(std430, binding = 13) writeonly buffer BBoxes { uvec2 bBoxes[]; };
layout(std430, binding = 14) buffer BCutState { uvec2 bCutState[]; };  // count | transition << 4, w bits
layout(std430, binding = 15) buffer BCutGroups { uint bCutGroups[]; };
// DrawElementsIndirectCommand: count, instance count, first index, base vertex, base instance.
layout(std430, binding = 16) writeonly buffer BCutCommand { uint bCutCommand[5]; };
layout(location = 0) uniform uint uPass;
layout(location = 1) uniform uint uNodes;    // the parent levels' nodes
layout(location = 2) uniform uint uGroupsX;  // workgroups per row of passes 0 and 2
shared uint sCount[256];

// Exclusive prefix sums of sCount in place, by one invocation (deterministic); the total.
uint scanShared() {
  uint sum = 0u;
  for (uint i = 0u; i < 256u; ++i) {
    uint v = sCount[i];
    sCount[i] = sum;
    sum += v;
  }
  return sum;
}
// Node g's level and index.
uint levelOf(uint g, out uint idx) {
  uint level = 0u;
  idx = g;
  while (level + 2u < uNode.z && idx >= bLevel[level].nodeCount) { idx -= bLevel[level].nodeCount; ++level; }
  return level;
}

void main() {
  uint lid = gl_LocalInvocationID.x;
  if (uPass == 1u) {
    uint groups = (uNodes + 255u) / 256u;
    uint chunk = (groups + 255u) / 256u;
    uint b = min(lid * chunk, groups), e = min(b + chunk, groups);
    uint sum = 0u;
    for (uint j = b; j < e; ++j) sum += bCutGroups[j];
    sCount[lid] = sum;
    barrier();
    if (lid == 0u) {
      uint total = scanShared();
      bCutCommand[0] = 36u;
      bCutCommand[1] = total;
      bCutCommand[2] = 0u;
      bCutCommand[3] = 0u;
      bCutCommand[4] = 0u;
    }
    barrier();
    uint off = sCount[lid];
    for (uint j = b; j < e; ++j) {
      uint v = bCutGroups[j];
      bCutGroups[j] = off;
      off += v;
    }
    return;
  }
  uint grp = gl_WorkGroupID.y * uGroupsX + gl_WorkGroupID.x;
  uint g = grp * 256u + lid;
  bool inside = g < uNodes && grp < (uNodes + 255u) / 256u;
  uint count = 0u;
  if (uPass == 0u) {
    uint word = 0u;
    float w = 0.0;
    if (inside) {
      uint idx;
      uint level = levelOf(g, idx);
      uvec3 c = coordAt(level, idx);
      bool reached = true;
      for (uint k = 0u; k < level && reached; ++k) reached = !nodeDrawState(k, c >> (level - k)).drawn;
      if (reached) {
        DrawState ds = nodeDrawState(level, c);
        if (ds.drawn) {
          count = ds.transition ? 8u : uint(bitCount(maskAt(level, idx)));
          word = count | (ds.transition ? 16u : 0u);
          w = ds.w;
        }
      }
      bCutState[g] = uvec2(word, floatBitsToUint(w));
    }
    sCount[lid] = count;
    barrier();
    if (lid == 0u) {
      uint sum = 0u;
      for (uint i = 0u; i < 256u; ++i) sum += sCount[i];
      if (grp < (uNodes + 255u) / 256u) bCutGroups[grp] = sum;
    }
    return;
  }
  // Pass 2.
  uvec2 st = inside ? bCutState[g] : uvec2(0u);
  count = st.x & 15u;
  sCount[lid] = count;
  barrier();
  if (lid == 0u) scanShared();
  barrier();
  if (count == 0u) return;
  uint at = bCutGroups[grp] + sCount[lid];
  bool trans = (st.x & 16u) != 0u;
  uint idx;
  uint level = levelOf(g, idx);
  uint mask = trans ? 0xFFu : maskAt(level, idx);
  uint wordY = st.y | (trans ? 0x80000000u : 0u);
  for (uint slot = 0u; slot < 8u; ++slot) {
    if (((mask >> slot) & 1u) == 0u) continue;
    bBoxes[at++] = uvec2(g * 8u + slot, wordY);
  }
}
)GLSL";

// Raster pipeline, vertex stage: one instance per drawn box, drawn indexed (8 corners,
// gl_VertexID = corner, 12 triangles wound counter-clockwise seen from outside); only back
// faces are rasterized, so a camera inside a box still gets its fragments. Object granularity:
// instance = parent * 8 + slot of the drawn level's parents (a transition) or a drawn node.
// Node granularity (kNodeLodOn and kNodeLod before it): instance = a record of the frame's box
// list (kNodeCutCompute), its (parent, slot, level, weight) the node cut's.
inline constexpr const char* kRasterVertex = R"GLSL(
#ifdef SVO_NODE_LOD
// kNodeCutCompute's records: x = 8 * (nodes above the parent's level + parent) + slot (the box
// key less one, nodeBoxKey), y = the parent's weight w bits | 1 << 31 in a transition.
layout(std430, binding = 13) readonly buffer BBoxes { uvec2 bBoxes[]; };
#endif
flat out vec3 vMin;
flat out vec3 vMax;
flat out vec3 vColor;
flat out vec3 vN0;
flat out vec3 vN1;
flat out uint vLerp;
flat out float vW;
flat out uint vId;
flat out uint vKey;
#ifdef SVO_SLAB
// The box's slab (kSlab): planes lo <= dot(vSlabN, x - grid minimum) <= hi; vSlabCut 0: no cut.
flat out vec3 vSlabN;
flat out vec2 vSlabLoHi;
flat out uint vSlabCut;
#endif


void main() {
  uint inst = uint(gl_InstanceID);
  uint drawn = uSize.z;
  float h = uGridMin.w * exp2(float(uSize.w - drawn));  // cell edge of the drawn level
  vec3 cell;
  vec3 lo = vec3(0.0), hi = vec3(1.0);
  Surf s;
  uint key = inst + 1u;
  // The slab planes (kSlab; the compute tracer's rule: a real child's own or blended planes, a
  // redundant box its parent's, a drawn node its own).
  bool cut = false;
  vec3 sn = vec3(0.0);
  float slo = 0.0, shi = 0.0;
#ifdef SVO_NODE_LOD
  // The record's box: child `slot` of node `parent` of level L, drawn as the compute ray caster
  // draws it under node granularity (a real child blended from the parent by the parent's own
  // w, a redundant box shrunk by its own scale nodeShrink(w)).
  uvec2 r = bBoxes[inst];
  key = r.x + 1u;
  uint slot = r.x & 7u;
  uint parent = r.x >> 3;
  uint L = 0u;
  while (L + 2u < uNode.z && parent >= bLevel[L].nodeCount) { parent -= bLevel[L].nodeCount; ++L; }
  bool trans = (r.y >> 31) != 0u;
  float w = uintBitsToFloat(r.y & 0x7FFFFFFFu);
  h = uGridMin.w * exp2(float(uSize.w - (L + 1u)));
  uvec3 pcell = coordAt(L, parent);
  cell = vec3(pcell * 2u + uvec3(slot & 1u, (slot >> 1) & 1u, (slot >> 2) & 1u));
  uint mask = maskAt(L, parent);
  if (((mask >> slot) & 1u) != 0u) {
    uint ci = childIndex(L, parent, slot, mask);
    s = realChildSurfW(L, parent, ci, trans, w);
    if (kSlab) cut = childPlanes(L, parent, pcell, ci, slot, trans, w, sn, slo, shi);
  } else {
    uint fi = uMode.y != 0u ? 14u : fadeIndexAt(L, parent, slot, mask);
    redundantFractionsS(slot, fi, nodeShrink(w), lo, hi);
    s = nodeSurf(L, parent);
    if (kSlab) {
      cut = nodePlanes(L, parent, pcell, sn, slo, shi);
      if (!fitToSlab(L, parent, pcell, slot, lo, hi)) hi = lo;  // the slab misses the cell: an empty box
      if (cut) thinSlab(sn, lo, hi, slo, shi);
    }
  }
#else
  if (uMode.x != 0u) {
    uint L = drawn - 1u;
    uint parent = inst >> 3;
    uint slot = inst & 7u;
    uvec3 pcell = coordAt(L, parent);
    cell = vec3(pcell * 2u + uvec3(slot & 1u, (slot >> 1) & 1u, (slot >> 2) & 1u));
    uint mask = maskAt(L, parent);
    if (((mask >> slot) & 1u) != 0u) {
      uint ci = childIndex(L, parent, slot, mask);
      s = realChildSurf(L, parent, ci, true);
      if (kSlab) cut = childPlanes(L, parent, pcell, ci, slot, true, uCam.z, sn, slo, shi);
    } else {
      uint fi = uMode.y != 0u ? 14u : fadeIndexAt(L, parent, slot, mask);
      redundantFractions(slot, fi, lo, hi);
      s = nodeSurf(L, parent);
      if (kSlab) {
        cut = nodePlanes(L, parent, pcell, sn, slo, shi);
        if (!fitToSlab(L, parent, pcell, slot, lo, hi)) hi = lo;  // the slab misses the cell: an empty box
        if (cut) thinSlab(sn, lo, hi, slo, shi);
      }
    }
  } else {
    uvec3 c = coordAt(drawn, inst);
    cell = vec3(c);
    s = nodeSurf(drawn, inst);
    if (kSlab) cut = nodePlanes(drawn, inst, c, sn, slo, shi);
  }
#endif
#ifdef SVO_SLAB
  vSlabN = sn;
  vSlabLoHi = vec2(slo, shi);
  vSlabCut = cut ? 1u : 0u;
#endif
  precise vec3 bmin = uGridMin.xyz + (cell + lo) * h;
  precise vec3 bmax = uGridMin.xyz + (cell + hi) * h;
  vMin = bmin;
  vMax = bmax;
  vColor = s.color;
  vN0 = s.n0;
  vN1 = s.n1;
  vLerp = s.lerp ? 1u : 0u;
  vW = s.w;
  vId = s.id;
  vKey = key;
  // The rasterized cube is enlarged by a small fraction of a pixel so that every pixel centre
  // whose ray hits the exact box gets a fragment despite rounding; the fragment stage decides
  // coverage by the ray test.
  // uShade.z: a pixel's footprint per unit of depth, in this space's units (orthographic: the
  // footprint itself); uDepthRow turns a point into its view depth.
  vec3 c = 0.5 * (bmin + bmax);
  float hd = 0.5 * length(bmax - bmin);
  float z = uFlags.x != 0u ? 1.0 : max(dot(uDepthRow.xyz, c - uEye.xyz) + hd * uDepthRow.w, 0.0);
  float margin = 0.05 * uShade.z * z + 1e-4 * h;
  int v = gl_VertexID;
  vec3 corner = vec3(float(v & 1), float((v >> 1) & 1), float((v >> 2) & 1));
  vec3 p = mix(bmin - vec3(margin), bmax + vec3(margin), corner);
  gl_Position = uViewProj * vec4(p, 1.0);
}
)GLSL";

// Ray-box test shared by the raster and approximate-node fragment stages.
inline constexpr const char* kRayBox = R"GLSL(
// Hit of the ray with the box inside [tMin, tMax] (t: the entry, at least tMin).
bool rayBoxRange(vec3 o, vec3 d, vec3 bmin, vec3 bmax, float tMin, float tMax, out float t) {
  float te = -kBig, tx = kBig;
  for (int a = 0; a < 3; ++a) {
    float da = d[a];
    if (abs(da) < 1e-20) da = 1e-20;
    precise float inv = 1.0 / da;
    precise float p0 = (bmin[a] - o[a]) * inv;
    precise float p1 = (bmax[a] - o[a]) * inv;
    te = max(te, min(p0, p1));
    tx = min(tx, max(p0, p1));
  }
  if (!(te < tx && tx > tMin && te <= tMax)) return false;
  t = max(te, tMin);
  return true;
}
bool rayBox(vec3 o, vec3 d, vec3 bmin, vec3 bmax, out float t) {
  return rayBoxRange(o, d, bmin, bmax, 0.0, uintBitsToFloat(0x7F800000u), t);
}
)GLSL";

// Raster pipeline, fragment stage. GlRenderer's targets (colour, linear depth, depth-and-id,
// box key; gl_FragDepth a linear code of the grid's depth range); with kSceneDefine first (the
// scene renderer), one colour output in the application's framebuffer and gl_FragDepth the
// window depth OpenGL would write for the same projection (camera.h windowDepth). With
// kSceneIdsDefine after it (the scene.h SceneRenderer on its own framebuffer), also the
// instance's user id, the node id, (instance handle + 1, box key) and the linear depth t, and
// gl_FragDepth = t times a power of two (exactly t's order: the nearest fragment wins). With
// kSceneMeasureDefine instead (GlTargets::measure), the scene program's window depth and colour
// plus (instance handle + 1, box key) at location 1: the same program draws into the
// application's framebuffer (location 1 masked) and into the renderer's key attachment.
inline constexpr const char* kSceneDefine = "#define SVO_SCENE 1\n";
inline constexpr const char* kSceneIdsDefine = "#define SVO_SCENE_IDS 1\n";
inline constexpr const char* kSceneMeasureDefine = "#define SVO_SCENE_MEASURE 1\n";
inline constexpr const char* kRasterFragment = R"GLSL(
flat in vec3 vMin;
flat in vec3 vMax;
flat in vec3 vColor;
flat in vec3 vN0;
flat in vec3 vN1;
flat in uint vLerp;
flat in float vW;
flat in uint vId;
flat in uint vKey;
#ifdef SVO_SLAB
flat in vec3 vSlabN;
flat in vec2 vSlabLoHi;
flat in uint vSlabCut;
#endif
#ifdef SVO_SCENE
layout(location = 0) out vec4 oColor;
#ifdef SVO_SCENE_IDS
layout(location = 1) out uint oUserId;
layout(location = 2) out uint oNodeId;
layout(location = 3) out uvec2 oInstanceKey;  // instance handle + 1, box key (vKey)
layout(location = 4) out float oT;
layout(location = 0) uniform uvec2 uInstance;  // user id, handle + 1
layout(location = 1) uniform float uTScale;    // a power of two: t * uTScale < 1
#elif defined(SVO_SCENE_MEASURE)
layout(location = 1) out uvec2 oInstanceKey;  // instance handle + 1, box key (vKey)
layout(location = 0) uniform uvec2 uInstance;  // user id, handle + 1
#endif
#else
layout(location = 0) out uvec4 oColor;
layout(location = 1) out float oDepth;
layout(location = 2) out uvec2 oDepthId;
layout(location = 3) out uint oKey;
#endif
void main() {
  int x = int(gl_FragCoord.x) - int(uFlags.z);
  int row = int(gl_FragCoord.y) - int(uFlags.w);
  int y = uWin.z != 0.0 ? row : int(uSize.y) - 1 - row;
  float t;
  vec3 d = rayDir(x, y);
  vec3 o = rayOrigin(x, y);
  float tNear = max(uRange.x, 0.0), tFar = uRange.y;
  if (!rayBoxRange(o, d, vMin, vMax, tNear, tFar, t)) discard;
  // The CPU tracer clips rays to its clip box (header bounds grown by whole cells): a box
  // counts only where the ray meets it inside that box's slab interval.
  {
    float tStart = tNear, tEnd = tFar, te = -kBig, tx = kBig;
    for (int a = 0; a < 3; ++a) {
      float da = d[a];
      if (abs(da) < 1e-20) da = 1e-20;
      precise float inv = 1.0 / da;
      precise float q0 = (uClipMin[a] - o[a]) * inv;
      precise float q1 = (uClipMax[a] - o[a]) * inv;
      precise float b0 = (vMin[a] - o[a]) * inv;
      precise float b1 = (vMax[a] - o[a]) * inv;
      tStart = max(tStart, min(q0, q1));
      tEnd = min(tEnd, max(q0, q1));
      te = max(te, min(b0, b1));
      tx = min(tx, max(b0, b1));
    }
    if (!(tStart < tEnd && tx > tStart && te < tEnd)) discard;
#ifdef SVO_SLAB
    // The slab (kSlab): the ray's part of the box between the planes, entered at be. The box's
    // rasterized back faces cover every pixel whose ray meets box ∩ slab; gl_FragDepth is the
    // slab entry, so the depth test keeps the nearest cut box.
    if (vSlabCut != 0u) {
      precise vec3 og = o - uGridMin.xyz;
      float be = te, bx = tx;
      if (!clipSlab(vSlabN, vSlabLoHi.x, vSlabLoHi.y, og, d, be, bx) || !(be < bx && bx > tStart && be < tEnd))
        discard;
      t = max(be, tNear);
    }
#endif
  }
  uvec3 rgb = shade(vColor, surfLightW(vN0, vN1, vLerp != 0u, vW, d));
#if defined(SVO_SCENE_IDS)
  gl_FragDepth = t * uTScale;
  oColor = vec4(vec3(rgb) * (1.0 / 255.0), 1.0);
  oUserId = uInstance.x;
  oNodeId = vId;
  oInstanceKey = uvec2(uInstance.y, vKey);
  oT = t;
#elif defined(SVO_SCENE)
  precise float wClip = uFlags.x != 0u ? 1.0 : t;
  precise float zNdc = (uWin.x * -t + uWin.y) / wClip;
  precise float zWin = uRange.z * zNdc + uRange.w;
  gl_FragDepth = zWin;
  oColor = vec4(vec3(rgb) * (1.0 / 255.0), 1.0);
#ifdef SVO_SCENE_MEASURE
  oInstanceKey = uvec2(uInstance.y, vKey);
#endif
#else
  gl_FragDepth = min(max((t - uDepth.z) * uDepth.w, 0.0), 1.0);
  uint code = depthCode(t);
  if (uMode.z != 0u) atomicMin(cMinDepth, code);
  oColor = uvec4(rgb, 255u);
  oDepth = t;
  oDepthId = uvec2(code, vId);
  oKey = vKey;
#endif
}
)GLSL";

// Full-screen triangle (no vertex buffers).
inline constexpr const char* kFullscreenVertex = R"GLSL(
void main() {
  vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
)GLSL";

// Occlusion-query pass: one sample per covered pixel of the depth-and-id target.
inline constexpr const char* kCoveredFragment = R"GLSL(
layout(binding = 0) uniform usampler2D tDepthId;
void main() {
  uvec2 v = texelFetch(tDepthId, ivec2(gl_FragCoord.xy), 0).xy;
  if (v.y == 0u) discard;
}
)GLSL";

// Approximate pattern node: the pixels of the box uBoxMin..uBoxMax over the rectangle uRect of
// the camera's pixel grid (not clipped to the image).
inline constexpr const char* kApproxFragment = R"GLSL(
void main() {
  int x = uRect.x + int(gl_FragCoord.x);
  int y = uRect.y + uRect.w - 1 - int(gl_FragCoord.y);
  float t;
  if (!rayBox(uEye.xyz, rayDir(x, y), uBoxMin.xyz, uBoxMax.xyz, t)) discard;
}
)GLSL";

// Per-frame statistics over the targets: covered pixels and distinct boxes (a bit per box key).
inline constexpr const char* kStatsCompute = R"GLSL(
layout(local_size_x = 8, local_size_y = 8) in;
layout(binding = 2, rg32ui) readonly uniform uimage2D iDepthId;
layout(binding = 3, r32ui) readonly uniform uimage2D iKey;
shared uint sCovered;
void main() {
  if (gl_LocalInvocationIndex == 0u) sCovered = 0u;
  barrier();
  ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x < int(uSize.x) && p.y < int(uSize.y)) {
    uvec2 v = imageLoad(iDepthId, p).xy;
    if (v.y != 0u) {
      atomicAdd(sCovered, 1u);
      if (uExtra.y != 0u) {
        uint k = imageLoad(iKey, p).x;
        uint bit = 1u << (k & 31u);
        uint old = atomicOr(bSeen[k >> 5], bit);
        if ((old & bit) == 0u) atomicAdd(cVoxels, 1u);
      }
    }
  }
  barrier();
  if (gl_LocalInvocationIndex == 0u && sCovered != 0u) atomicAdd(cCovered, sCovered);
}
)GLSL";

// One 2x2 minimum pass of the reduction: (R, G) lexicographic; edge blocks use what they have.
inline constexpr const char* kReduceCompute = R"GLSL(
layout(local_size_x = 8, local_size_y = 8) in;
layout(binding = 4, rg32ui) readonly uniform uimage2D iSrc;
layout(binding = 5, rg32ui) writeonly uniform uimage2D iDst;
layout(location = 0) uniform uvec2 uSrcSize;
void main() {
  uvec2 o = gl_GlobalInvocationID.xy;
  uvec2 dst = (uSrcSize + 1u) / 2u;
  if (o.x >= dst.x || o.y >= dst.y) return;
  uvec2 best = uvec2(0xFFFFFFFFu, 0u);
  bool any = false;
  for (uint dy = 0u; dy < 2u; ++dy)
    for (uint dx = 0u; dx < 2u; ++dx) {
      uvec2 s = o * 2u + uvec2(dx, dy);
      if (s.x >= uSrcSize.x || s.y >= uSrcSize.y) continue;
      uvec2 v = imageLoad(iSrc, ivec2(s)).xy;
      if (!any || v.x < best.x || (v.x == best.x && v.y < best.y)) best = v;
      any = true;
    }
  imageStore(iDst, ivec2(o), uvec4(best, 0u, 0u));
}
)GLSL";

// Passes over the depth-and-id target with counters: mode 0 atomic minimum depth of the node
// pixels, mode 1 smallest id at that depth, mode 2 pixels of node uId.
inline constexpr const char* kScanCompute = R"GLSL(
layout(local_size_x = 8, local_size_y = 8) in;
layout(binding = 2, rg32ui) readonly uniform uimage2D iDepthId;
layout(location = 0) uniform uint uScanMode;
layout(location = 1) uniform uint uId;
layout(location = 2) uniform uint uIdHi;  // mode 2 counts ids in [uId, uIdHi]
shared uint sCount;
void main() {
  if (gl_LocalInvocationIndex == 0u) sCount = 0u;
  barrier();
  ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x < int(uSize.x) && p.y < int(uSize.y)) {
    uvec2 v = imageLoad(iDepthId, p).xy;
    if (v.y != 0u) {
      if (uScanMode == 0u) atomicMin(cMinDepth, v.x);
      else if (uScanMode == 1u) { if (v.x == cMinDepth) atomicMin(cMinId, v.y); }
      else if (v.y >= uId && v.y <= uIdHi) atomicAdd(sCount, 1u);
    }
  }
  barrier();
  if (gl_LocalInvocationIndex == 0u && sCount != 0u) atomicAdd(cFill, sCount);
}
)GLSL";

}  // namespace svo::runtime::gl::shaders
