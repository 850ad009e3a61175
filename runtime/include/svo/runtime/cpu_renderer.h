// svo/runtime/cpu_renderer.h
// Brief (API): the CPU ray tracer behind the Renderer interface. Front-to-back octree traversal
// (parametric, Revelles-style: child slab intervals are halved from the parent's, so a plane's
// ray parameter is computed once and shared by every cell on it) that stops at the drawn level
// and tests that level's real and redundant boxes. Multithreaded with TBB over image tiles,
// capped by RenderOptions::max_threads. Stateless: render() may be called concurrently from
// several threads on one CpuRenderer. Needs no memory per node; per render it allocates only the
// frame and, when counting voxels, one 8-byte key per covered pixel.
#pragma once

#include "svo/runtime/renderer.h"

#include <memory>

namespace svo::runtime {

class CpuRenderer final : public Renderer {
 public:
  const char* name() const override { return "cpu"; }
  Error render(const SvoObject& object, const Camera& camera, const RenderOptions& options, Frame* frame) override;
};

std::unique_ptr<Renderer> makeCpuRenderer();

}  // namespace svo::runtime
