// svo/runtime/supersample.h
// Brief (API): supersampling (SSAA) for any Renderer backend. One render at k*W x k*H with the same
// camera (eye, target, up, vertical fov; the aspect is unchanged), then every k x k block of
// samples box-filtered to one pixel of the W x H output. Pixel (x, y) of the output thus
// averages the rays through the k x k stratified sub-pixel centres
// ((x + (i + 0.5) / k) / W, (y + (j + 0.5) / k) / H), i, j = 0 .. k-1, of the camera's own
// pixel grid (camera.h: the ray rule at the k-times finer grid). docs/RUNTIME.md, "Supersampling".
//
// Filtering of one k x k block (all of it deterministic and independent of the thread count:
// each output pixel is computed from its own block in a fixed order):
//  - colour: every sample (background samples included, with their options.background colour)
//    decoded from sRGB8 to linear light with srgbToLinearTable (shading.h), averaged with equal
//    weights 1/k^2, encoded with linearToSrgbTable and rounded to 8 bits as the shader rounds.
//  - coverage: 1 when ANY sample of the block is covered, else 0 (a pixel the object touches at
//    all counts as covered; FrameStats::pixels_covered counts these at output resolution).
//  - depth: the minimum over the covered samples (+inf when none), when the big frame has depth.
//  - ids: the id of the nearest covered sample (smallest depth; on equal depth, or when the big
//    frame has no depth, the first covered sample in row-major order within the block); 0 when
//    none. Present when the big frame has ids.
//  - stats: those of the big render (rays = all k^2 W H samples, nodes_visited, voxels_drawn =
//    distinct voxels seen by at least one sample, lambda, level, weight, drawn_level), except
//    pixels_covered (output resolution) and render_ms (wall time of render plus filter).
// With k = 1 renderSupersampled is the plain render: the same call, the same bytes.
#pragma once

#include "svo/runtime/camera.h"
#include "svo/runtime/renderer.h"

#include <string>

namespace svo::runtime {

inline constexpr unsigned kMaxSupersample = 8;  // samples per pixel side (k), 1 .. 8

// Ok when `camera` is valid (validateCamera) and a k*W x k*H image is within the renderers'
// limits (kMaxImageSide per side, kMaxImagePixels in all) with 1 <= k <= kMaxSupersample; else
// InvalidArgument with one sentence saying which limit is broken. Computed in 64 bits: no overflow for any input.
Error validateSupersample(const Camera& camera, unsigned k);

// Box-filters `big` (k*W x k*H, as a Renderer wrote it: colour, coverage, and depth and ids
// when present) into *out (W x H), as the header comment says. out->stats is big.stats with
// pixels_covered recounted at W x H (render_ms copied). `max_threads` as
// RenderOptions::max_threads. Returns ok, or InvalidArgument with one sentence when k is outside
// 1 .. kMaxSupersample, the big frame's size is not a multiple of k, or its buffers do not
// match its size (*out is then unspecified). `out` must not alias `big`.
Error boxFilterFrame(const Frame& big, unsigned k, unsigned max_threads, Frame* out);

// Renders `object` through `renderer` at k times the camera's resolution per side and
// box-filters to camera.width x camera.height into *frame. `options` are passed to the
// big render unchanged, except that depth is also requested when ids are (the nearest sample
// picks the id) and dropped again from *frame if options.want_depth is false. Same return
// contract as Renderer::render: ok, or why nothing was rendered (bad k or
// size first, via validateSupersample; then the backend's own message). Memory: the big frame
// (k^2 times the output's buffers) lives for the duration of the call.
Error renderSupersampled(Renderer& renderer, const SvoObject& object, const Camera& camera,
                         const RenderOptions& options, unsigned k, Frame* frame);

}  // namespace svo::runtime
