// svo/format/slab.h
// Brief: the per-node surface slab of format 1.1 (issue 17): one byte per node that cuts the
// node's cube down to the slab around the surface it stands for, oriented by the node's own
// stored normal (so the orientation costs nothing). Header-only, standard library only.
//
// The shape of a node is  cube ∩ { x : |dot(x - c, n) / s - o| <= h }  with c the cell centre,
// s the cell's edge length, n the node's decoded normal (decodeNormalOct16, unit), o the
// offset and h the half thickness, both in units of s. Byte = (oq << 3) | hq:
//  - oq in 0..31: o = (oq - 15.5) * kSlabOffsetStep, over [-sqrt(3)/2, sqrt(3)/2];
//  - hq in 0..6: h = kSlabHalf[hq]; hq = 7 is the whole cube (o = 0, h = sqrt(3)/2, which
//    holds every point of the cube), canonical only with oq = 0 (byte kSlabFull).
// encodeSlab is conservative: the decoded slab contains [dmin, dmax] whenever a byte other
// than kSlabFull is returned (checked in double; the float decode differs by < 1e-7 s).
#pragma once

#include <cstdint>

namespace svo::format {

inline constexpr double kSlabSqrt3Half = 0.86602540378443864676;
inline constexpr double kSlabOffsetStep = kSlabSqrt3Half / 15.5;
inline constexpr double kSlabHalf[8] = {0.0, 1.0 / 64, 1.0 / 32, 1.0 / 16, 1.0 / 8, 1.0 / 4, 1.0 / 2, kSlabSqrt3Half};
inline constexpr std::uint8_t kSlabFull = 0x07;

struct Slab {
  float offset = 0.0f;  // o, in cell edges, along the node's normal from the cell centre
  float half = static_cast<float>(kSlabSqrt3Half);  // h, in cell edges
  bool full = true;     // the whole cube (no cut)
};

// A byte the writer may store: hq = 7 (whole cube) only with oq = 0. validateFull rejects others.
inline constexpr bool isCanonicalSlab(std::uint8_t b) { return (b & 7u) != 7u || b == kSlabFull; }

inline Slab decodeSlab(std::uint8_t b) {
  Slab s;
  const unsigned hq = b & 7u, oq = b >> 3;
  if (hq == 7u) return s;
  s.full = false;
  s.offset = static_cast<float>((static_cast<double>(oq) - 15.5) * kSlabOffsetStep);
  s.half = static_cast<float>(kSlabHalf[hq]);
  return s;
}

// The smallest slab (by h, then by |o - (dmin + dmax) / 2|, then by oq) whose interval
// [o - h, o + h] contains [dmin, dmax] (cell-edge units, along the node's decoded normal from
// the cell centre); kSlabFull when none does or when the interval is empty or not finite.
inline std::uint8_t encodeSlab(double dmin, double dmax) {
  if (!(dmin <= dmax) || !(dmax - dmin < 2.0 * kSlabSqrt3Half + 1.0)) return kSlabFull;
  const double mid = 0.5 * (dmin + dmax);
  int bestH = 7, bestO = 0;
  double bestDist = 0.0;
  for (int oq = 0; oq < 32; ++oq) {
    const double o = (oq - 15.5) * kSlabOffsetStep;
    // An offset that needs more than the best half thickness so far (more than 1/2 while there
    // is none) cannot win: skipped before the search for its hq, and once o - dmin alone is
    // too much, so is every later offset's (o grows with oq): the same result as trying all
    // 32, a few times faster (the bake encodes every node).
    const double limit = kSlabHalf[bestH == 7 ? 6 : bestH];
    if (o - dmin > limit) break;
    const double need = (o - dmin > dmax - o) ? o - dmin : dmax - o;
    if (need > limit) continue;
    int hq = 0;
    while (hq < 7 && kSlabHalf[hq] < need) ++hq;
    if (hq == 7) continue;
    const double dist = o > mid ? o - mid : mid - o;
    if (hq < bestH || (hq == bestH && dist < bestDist)) {
      bestH = hq;
      bestO = oq;
      bestDist = dist;
    }
  }
  if (bestH == 7) return kSlabFull;
  return static_cast<std::uint8_t>((bestO << 3) | bestH);
}

}  // namespace svo::format
