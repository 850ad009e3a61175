// The one error type of the runtime API (error.h): the code a caller switches on for each kind
// of failure of open, render and evaluate, the messages (unchanged from the string API), and
// that a wrapping call (cross-fade, supersampling, the LOD controller's passes, a FillSource)
// passes the inner call's code through.
#include "shapes.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/lod.h"
#include "svo/runtime/supersample.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <type_traits>
#include <unistd.h>
#include <utility>

using namespace svo;
using namespace svo::runtime;

namespace {

// The fallible calls return Error (and so are [[nodiscard]] through the struct).
static_assert(std::is_same_v<decltype(std::declval<Renderer&>().render(std::declval<const SvoObject&>(),
                                                                       std::declval<const Camera&>(),
                                                                       std::declval<const RenderOptions&>(), nullptr)),
                             Error>);
static_assert(std::is_same_v<decltype(SvoObject::open(std::string(), nullptr)), Error>);
static_assert(
    std::is_same_v<decltype(std::declval<LodController&>().evaluate(std::declval<const Camera&>(), nullptr, nullptr)),
                   Error>);
static_assert(
    std::is_same_v<decltype(validateOptions(std::declval<const SvoObject&>(), std::declval<const RenderOptions&>())),
                   Error>);

std::string tempPath(const std::string& name) {
  return ::testing::TempDir() + "svo_err_" + std::to_string(::getpid()) + "_" + name;
}

const SvoObject& box() {
  static const SvoObject o = test::toObject(test::solidBox(16), "box");
  return o;
}

// A backend that fails every render with a fixed error (a GL error, a GPU limit).
class FailingRenderer final : public Renderer {
 public:
  explicit FailingRenderer(Error e) : error_(std::move(e)) {}
  const char* name() const override { return "failing"; }
  Error render(const SvoObject&, const Camera&, const RenderOptions&, Frame*) override { return error_; }

 private:
  Error error_;
};

// A FillSource whose depth/id pass fails (the GL fill source on a lost context).
class FailingFillSource final : public FillSource {
 public:
  Error nearest(const Camera&, std::uint32_t, float, float, bool, std::uint64_t, FillSample*) override {
    return Error::make(ErrorCode::BackendFailure, "OpenGL error during the depth-and-id pass: lost");
  }
  Error countIds(std::uint32_t, std::uint32_t, std::uint64_t*) override {
    return Error::make(ErrorCode::BackendFailure, "OpenGL error counting ids: lost");
  }
};

}  // namespace

TEST(ErrorCodes, Names) {
  EXPECT_STREQ(errorCodeName(ErrorCode::Ok), "ok");
  EXPECT_STREQ(errorCodeName(ErrorCode::InvalidArgument), "invalid-argument");
  EXPECT_STREQ(errorCodeName(ErrorCode::InvalidFile), "invalid-file");
  EXPECT_STREQ(errorCodeName(ErrorCode::IoError), "io-error");
  EXPECT_STREQ(errorCodeName(ErrorCode::BackendFailure), "backend-failure");
  const Error ok;
  EXPECT_FALSE(ok);
  EXPECT_TRUE(ok.ok());
  EXPECT_TRUE(Error::fromMessage("").ok());
  EXPECT_EQ(Error::fromMessage("x", ErrorCode::Unsupported).code, ErrorCode::Unsupported);
}

TEST(ErrorCodes, OpenMissingFileIsIoError) {
  SvoObject obj;
  const std::string path = tempPath("missing.svo");
  const Error e = SvoObject::open(path, &obj);
  EXPECT_EQ(e.code, ErrorCode::IoError) << errorCodeName(e.code);
  EXPECT_NE(e.message.find(path), std::string::npos) << e.message;
  EXPECT_TRUE(obj.empty());
  std::shared_ptr<const SvoObject> shared;
  EXPECT_EQ(openObject(path, &shared).code, ErrorCode::IoError);
}

TEST(ErrorCodes, OpenTruncatedFileIsInvalidFile) {
  std::vector<std::uint8_t> bytes;
  ASSERT_FALSE(format::serialize(test::solidBox(16), &bytes));
  // Every truncation of a valid image, quick and full validation: InvalidFile naming the input.
  for (std::size_t n = 0; n < bytes.size(); ++n) {
    SvoObject obj;
    const std::vector<std::uint8_t> cut(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(n));
    const Error e = SvoObject::fromBytes(cut, &obj, n % 2 == 0, "cut.svo");
    ASSERT_EQ(e.code, ErrorCode::InvalidFile) << n << ": " << e.message;
    ASSERT_EQ(e.message.rfind("cut.svo: ", 0), 0u) << e.message;
    ASSERT_TRUE(obj.empty());
  }
  // The same through a file on disk.
  const std::string path = tempPath("truncated.svo");
  {
    std::ofstream out(path, std::ios::binary);
    out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size() / 2));
  }
  SvoObject obj;
  const Error e = SvoObject::open(path, &obj);
  EXPECT_EQ(e.code, ErrorCode::InvalidFile) << e.message;
  EXPECT_NE(e.message.find(path), std::string::npos) << e.message;
  std::remove(path.c_str());
  // A flipped payload byte: the full validation's InvalidFile; an empty object's is the caller's.
  std::vector<std::uint8_t> flipped = bytes;
  ASSERT_GT(flipped.size(), 40u);
  flipped[flipped.size() - 40] ^= 0x5A;
  ASSERT_TRUE(SvoObject::fromBytes(flipped, &obj, false, "flip.svo").ok());
  EXPECT_EQ(obj.validateFull().code, ErrorCode::InvalidFile);
  EXPECT_EQ(SvoObject::fromBytes(flipped, &obj, true, "flip.svo").code, ErrorCode::InvalidFile);
  EXPECT_EQ(SvoObject().validateFull().code, ErrorCode::InvalidArgument);
}

TEST(ErrorCodes, RenderBadInputIsInvalidArgumentWithTheSameMessages) {
  CpuRenderer r;
  const Camera cam = defaultCamera(box().bounds(), 32, 24);
  Frame f;
  RenderOptions o;
  o.lambda = 99.0;
  Error e = r.render(box(), cam, o, &f);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_EQ(e.message, "lod 99.000000 is outside 0..4 (the object's levels)");
  o.lambda = 1.0;
  Camera bad = cam;
  bad.width = 0;
  e = r.render(box(), bad, o, &f);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_EQ(e.message, "image width 0 is outside 1..16384");
  EXPECT_EQ(e.message, validateCamera(bad).message);
  e = r.render(SvoObject(), cam, o, &f);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_EQ(e.message, "no object is open");
  o.shading.ambient = -1.0f;
  e = r.render(box(), cam, o, &f);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_EQ(e.message, "ambient and diffuse must be finite and >= 0");
  EXPECT_EQ(validateShading(o.shading).message, e.message);
  o.shading = Shading{};
  o.transition = Transition::CrossFade;
  o.lambda = -1.0;
  EXPECT_EQ(r.render(box(), cam, o, &f).code, ErrorCode::InvalidArgument);
  e = renderSupersampled(r, box(), cam, RenderOptions{}, 0, &f);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_EQ(e.message, "supersampling factor 0 is outside 1..8");
  // Success: ok, empty message.
  e = r.render(box(), cam, RenderOptions{}, &f);
  EXPECT_TRUE(e.ok()) << e.message;
  EXPECT_EQ(e.message, "");
}

TEST(ErrorCodes, WrappersKeepTheBackendsCode) {
  const Camera cam = defaultCamera(box().bounds(), 32, 24);
  Frame f;
  FailingRenderer unsupported(Error::make(ErrorCode::Unsupported, "too large for this GPU"));
  RenderOptions o;
  o.transition = Transition::CrossFade;
  o.lambda = 1.5;
  Error e = renderCrossFade(unsupported, box(), cam, o, &f);
  EXPECT_EQ(e.code, ErrorCode::Unsupported);
  EXPECT_EQ(e.message, "too large for this GPU");
  e = renderSupersampled(unsupported, box(), cam, RenderOptions{}, 2, &f);
  EXPECT_EQ(e.code, ErrorCode::Unsupported);

  // The LOD controller's own depth/id pass: the renderer's code, its name before the message.
  FailingRenderer gl(Error::make(ErrorCode::BackendFailure, "OpenGL error during rendering: lost"));
  LodParams p;
  p.policy = LodPolicy::FillAccurate;
  LodController c(box(), p, &gl);
  ASSERT_EQ(c.error(), "");
  double lambda = -1.0;
  e = c.evaluate(cam, nullptr, &lambda);
  EXPECT_EQ(e.code, ErrorCode::BackendFailure);
  EXPECT_EQ(e.message, "failing renderer: OpenGL error during rendering: lost");
  EXPECT_EQ(lambda, -1.0);  // unchanged on failure
  // Through a FillSource.
  CpuRenderer cpu;
  LodController viaSource(box(), p, &cpu);
  FailingFillSource source;
  viaSource.setFillSource(&source);
  e = viaSource.evaluate(cam, nullptr, &lambda);
  EXPECT_EQ(e.code, ErrorCode::BackendFailure);
  EXPECT_EQ(e.message, "OpenGL error during the depth-and-id pass: lost");
}

TEST(ErrorCodes, EvaluateBadCameraIsInvalidArgument) {
  CpuRenderer cpu;
  LodController c(box(), LodParams{}, &cpu);
  Camera cam = defaultCamera(box().bounds(), 32, 24);
  double lambda = -1.0;
  Camera bad = cam;
  bad.target = bad.eye;
  Error e = c.evaluate(bad, nullptr, &lambda);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_EQ(e.message, "eye and target coincide");
  bad = cam;
  bad.shift_x = 3.0;  // orthographic cameras are evaluated (LodOrtho.*); off-centre ones are not
  e = c.evaluate(bad, nullptr, &lambda);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_EQ(e.message, "LOD evaluation needs a centred projection (shift of at most one pixel)");
  EXPECT_EQ(lambda, -1.0);
  EXPECT_TRUE(c.evaluate(cam, nullptr, &lambda).ok());
  EXPECT_GE(lambda, 0.0);

  // A controller that cannot run: its stored sentence, as InvalidArgument.
  LodParams p;
  p.pixel_target = -1.0;
  LodController broken(box(), p, &cpu);
  EXPECT_EQ(broken.error(), "pixel target must be a finite number > 0");
  e = broken.evaluate(cam, nullptr, &lambda);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_EQ(e.message, broken.error());
  EXPECT_EQ(validateLodParams(p).code, ErrorCode::InvalidArgument);

  // The LOD pieces.
  LodParams q;
  e = setLodParam(&q, "no-such-param", "1");
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_EQ(e.message, "unknown LOD parameter '--no-such-param'");
  EXPECT_TRUE(setLodParam(&q, "pixel-target", "2").ok());
  NodeLod n;
  EXPECT_EQ(nodeLodFor(SvoObject(), q, cam, &n).code, ErrorCode::InvalidArgument);
  DepthIdBuffer buffer;
  Frame noDepth;
  noDepth.width = noDepth.height = 4;
  e = packDepthIds(noDepth, 0.0f, 1.0f, &buffer);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_EQ(e.message, "frame has no depth or id buffer of its size (render with want_depth and want_ids)");
}
