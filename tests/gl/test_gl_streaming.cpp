// The OpenGL backend on a streamed object (streaming.h): it uploads the resident prefix of
// levels, uploads again when the prefix changes (the old upload is freed), and draws what it
// draws for the whole file at every lambda the resident levels allow.
#include "gl_test_util.h"
#include "svo/runtime/image_metrics.h"
#include "svo/runtime/streaming.h"

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <vector>

using namespace svo;
using namespace svo::runtime;

namespace {

class BytesReader final : public RangeReader {
 public:
  explicit BytesReader(std::vector<std::uint8_t> b) : bytes_(std::move(b)) {}
  const std::string& name() const override { return name_; }
  std::uint64_t size() const override { return bytes_.size(); }
  format::Error read(std::uint64_t offset, std::uint64_t size, std::uint8_t* out) override {
    if (offset > bytes_.size() || size > bytes_.size() - offset) return format::Error{format::Status::Truncated, "short read"};
    std::copy(bytes_.begin() + static_cast<std::ptrdiff_t>(offset), bytes_.begin() + static_cast<std::ptrdiff_t>(offset + size), out);
    return {};
  }

 private:
  std::vector<std::uint8_t> bytes_;
  std::string name_ = "sphere32.svo";
};

}  // namespace

TEST(GlStreaming, DrawsTheResidentPrefixLikeTheWholeFile) {
  SVO_GL_OR_SKIP(gl);
  for (gl::Pipeline pipeline : {gl::Pipeline::Compute, gl::Pipeline::Raster}) {
  SCOPED_TRACE(pipeline == gl::Pipeline::Compute ? "compute" : "raster");
  gl->setPipeline(pipeline);
  const format::Tree tree = test::sphereShell(32);
  std::vector<std::uint8_t> bytes;
  ASSERT_FALSE(format::serialize(tree, &bytes));
  const SvoObject whole = test::toObject(tree, "sphere32");
  StreamingOptions o;
  o.background = false;
  o.initial_bytes = 0;
  std::unique_ptr<StreamedObject> s;
  ASSERT_FALSE(StreamedObject::open(std::make_unique<BytesReader>(bytes), o, &s));
  const Camera cam = test::viewOf(whole, 96, 72, glm::dvec3(0.3, 0.4, 1.0));
  for (;;) {
    const std::uint32_t top = s->object().finestLevel();
    // Mid-transition into the finest resident level: the same levels drawn the same way.
    if (top >= 1) {
      const double lambda = top - 0.5;
      const Frame g = test::renderWith(*gl, s->object(), cam, lambda, Transition::Paper);
      const Frame w = test::renderWith(*gl, whole, cam, lambda, Transition::Paper);
      EXPECT_EQ(g.color, w.color) << "resident levels " << top + 1 << ", lambda " << lambda;
      EXPECT_EQ(g.coverage, w.coverage) << "resident levels " << top + 1 << ", lambda " << lambda;
    }
    // At the finest resident level the whole file draws the next level's boxes at w = 0, the
    // same picture but for rays that graze a shared face (renderer.h "Exactness").
    const Frame g = test::renderWith(*gl, s->object(), cam, top, Transition::Paper);
    const Frame w = test::renderWith(*gl, whole, cam, top, Transition::Paper);
    EXPECT_GE(psnrSrgb(g, w), 40.0) << "resident levels " << top + 1;
    // Exactly one upload of the streamed object is held: the resident prefix.
    EXPECT_GT(gl->memory(s->object()).total(), 0u);
    if (top + 1 == s->object().fileLevelCount()) break;
    const std::uint64_t before = gl->allocated().objects;
    const std::uint64_t old = gl->memory(s->object()).total();
    ASSERT_TRUE(s->update(top + 1.0, top));
    const Frame next = test::renderWith(*gl, s->object(), cam, top + 1.0, Transition::Paper);
    EXPECT_GT(next.stats.pixels_covered, 0u);
    EXPECT_EQ(gl->allocated().objects, before - old + gl->memory(s->object()).total()) << "the old upload was not freed";
  }
  EXPECT_EQ(gl->memory(s->object()).total(), gl->memory(whole).total());
  gl->evict(s->object());
  EXPECT_EQ(gl->memory(s->object()).total(), 0u);
  gl->evict(whole);
  }
  gl->setPipeline(gl::Pipeline::Compute);
}
