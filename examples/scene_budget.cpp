// An application's use of the svo runtime: a scene of many instances of one .svo object drawn
// into the application's own colour and depth buffers (which already hold its own geometry, a
// ground plane), with one voxel budget for the whole scene, over a few frames of a moving
// camera given as view and projection matrices.
//
//   scene_budget OBJECT.svo [INSTANCES [BUDGET_VOXELS]]
//
// Prints one line per frame, then "budget held" when the last frame's estimate is within the
// budget (lambdas move at most the slew limit per frame, so a budget below the first frame's
// cost is reached over a few frames, not at once: that is what keeps the transition pop-free).
#include <svo/runtime/camera.h>
#include <svo/runtime/error.h>
#include <svo/runtime/object.h>
#include <svo/runtime/scene.h>
#include <svo/runtime/scene_lod.h>
#include <svo/runtime/version.h>

#include <glm/glm.hpp>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/type_ptr.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

using namespace svo::runtime;

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: scene_budget OBJECT.svo [INSTANCES [BUDGET_VOXELS]]\n");
    return 1;
  }
  const int count = argc > 2 ? std::atoi(argv[2]) : 64;
  const long long budget = argc > 3 ? std::atoll(argv[3]) : 2000;
  if (count < 1 || count > 100000 || budget < 1) {
    std::fprintf(stderr, "scene_budget: INSTANCES must be 1..100000 and BUDGET_VOXELS >= 1\n");
    return 1;
  }
  std::printf("svo runtime %s\n", SVO_VERSION_STRING);

  // One shared object, `count` instances on a grid with yaw rotations.
  std::shared_ptr<const SvoObject> object;
  if (Error e = openObject(argv[1], &object); e) {
    std::fprintf(stderr, "%s: %s\n", errorCodeName(e.code), e.message.c_str());
    return 2;
  }
  Scene scene;
  ObjectHandle obj;
  if (Error e = scene.addObject(object, &obj); e) {
    std::fprintf(stderr, "%s: %s\n", errorCodeName(e.code), e.message.c_str());
    return 3;
  }
  const Bounds b = object->bounds();
  const float size = glm::length(b.extent());
  const int side = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(count))));
  for (int i = 0; i < count; ++i) {
    const float x = (static_cast<float>(i % side) - 0.5f * static_cast<float>(side)) * 1.5f * size;
    const float z = -static_cast<float>(i / side) * 1.5f * size;
    const Transform t = Transform::translation(x, -b.min.y, z) * Transform::rotation(static_cast<float>(i * 37 % 360), 0, 1, 0) *
                        Transform::translation(-b.center().x, 0, -b.center().z);
    if (Error e = scene.addInstance(obj, t, static_cast<std::uint32_t>(i + 1), nullptr); e) {
      std::fprintf(stderr, "%s\n", e.message.c_str());
      return 3;
    }
  }

  // The application's buffers: RGBA8 colour and a float depth buffer in window depth, holding
  // its ground plane (y = 0) as OpenGL would have drawn it.
  const std::uint32_t W = 320, H = 180;
  std::vector<std::uint8_t> rgba(4 * W * H);
  std::vector<float> depth(W * H);
  SceneLodParams lp;
  lp.budget_voxels = static_cast<std::uint64_t>(budget);
  SceneLod lod(lp);
  if (!lod.error().empty()) {
    std::fprintf(stderr, "%s\n", lod.error().c_str());
    return 3;
  }
  auto renderer = makeCpuSceneRenderer();
  SceneStats stats;
  bool haveStats = false, held = false;
  const int frames = 6;
  for (int f = 0; f < frames; ++f) {
    const glm::vec3 eye(0.0f, 2.0f * size, (3.0f - 0.3f * static_cast<float>(f)) * size);
    const glm::vec3 target(0.0f, 0.0f, -0.5f * static_cast<float>(side) * size);
    const glm::mat4 view = glm::lookAt(eye, target, glm::vec3(0, 1, 0));
    const glm::mat4 proj = glm::perspective(glm::radians(50.0f), float(W) / float(H), 0.05f * size, 200.0f * size);
    CameraBasis basis;
    if (Error e = basisFromMatrices(glm::value_ptr(view), glm::value_ptr(proj), W, H, &basis); e) {
      std::fprintf(stderr, "camera: %s\n", e.message.c_str());
      return 4;
    }
    // The application draws its ground: grey, depth of the plane y = 0 per pixel (1 = sky).
    for (std::uint32_t y = 0; y < H; ++y)
      for (std::uint32_t x = 0; x < W; ++x) {
        const glm::vec3 o = basis.rayOrigin(x, y), d = basis.rayDirection(x, y);
        const float t = d.y < 0.0f ? -o.y / d.y : -1.0f;
        const bool ground = t > basis.near_depth && t < basis.far_depth;
        depth[y * W + x] = ground ? windowDepth(basis, t, ClipDepth::NegativeOneToOne) : 1.0f;
        std::uint8_t* p = &rgba[4 * (y * W + x)];
        p[0] = p[1] = p[2] = ground ? 90 : 160;
        p[3] = 255;
      }
    // The LOD controllers take the world camera (eye, target, up, fov, size).
    Camera cam;
    cam.eye = glm::dvec3(eye);
    cam.target = glm::dvec3(target);
    cam.fov_deg = 50.0;
    cam.width = W;
    cam.height = H;
    SceneRenderOptions options;
    SceneLodStats ls;
    if (Error e = lod.evaluate(scene, cam, haveStats ? &stats : nullptr, &options.lambdas, &ls); e) {
      std::fprintf(stderr, "lod: %s\n", e.message.c_str());
      return 4;
    }
    RenderTargets t;
    t.width = W;
    t.height = H;
    t.color = rgba.data();
    t.color_stride = 4 * W;
    t.color_format = ColorFormat::RGBA8;
    t.depth = depth.data();
    t.depth_stride = W;
    t.depth_mode = DepthMode::Window;
    if (Error e = renderer->renderScene(scene, basis, options, t, &stats); e) {
      std::fprintf(stderr, "render: %s: %s\n", errorCodeName(e.code), e.message.c_str());
      return 4;
    }
    haveStats = true;
    held = ls.budget_met && ls.est_voxels <= static_cast<double>(budget) * 1.0001;
    std::printf("frame %d: %u of %zu instances visible, %llu voxels drawn (estimate %.0f, budget %lld), %llu px\n", f,
                stats.visible_instances, scene.instanceCount(),
                static_cast<unsigned long long>(stats.total.voxels_drawn), ls.est_voxels, budget,
                static_cast<unsigned long long>(stats.total.pixels_covered));
  }
  std::printf("frames=%d %s\n", frames, held ? "budget held" : "budget exceeded");
  return held ? 0 : 5;
}
