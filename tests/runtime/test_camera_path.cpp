// Keyframe camera paths (svo/runtime/camera_path.h): the spline passes through every keyframe at
// its frame and through the first and last exactly, is C1 (no velocity jump at a keyframe of a
// zig-zag, which a polyline through the same keyframes has), keeps the eye at about constant
// speed, fills in the default up and fov, holds repeated values, keeps the fov in range, and
// every malformed file is one InvalidFile error naming the file, the JSON path and the reason; the
// schema states the reader's rules.
#include "svo/runtime/camera_path.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

using namespace svo::runtime;

namespace {

std::vector<CameraKeyframe> parse(const std::string& text) {
  std::vector<CameraKeyframe> k;
  const Error e = parseCameraKeyframes(text, "p.json", &k);
  EXPECT_FALSE(e) << e.message;
  return k;
}

KeyframePath build(const std::vector<CameraKeyframe>& keys, int frames, const Camera& base = Camera{}) {
  KeyframePath p;
  const Error e = KeyframePath::make(keys, base, frames, "p.json", &p);
  EXPECT_FALSE(e) << e.message;
  return p;
}

double maxNorm(const glm::dvec3& v) { return std::max({std::fabs(v.x), std::fabs(v.y), std::fabs(v.z)}); }

// Largest change of the per-frame velocity of `pos` between consecutive frames, relative to the
// mean speed: O(1/frames) for a C1 path, O(1) at a corner.
double maxVelocityJump(const std::vector<glm::dvec3>& pos) {
  double jump = 0.0, speed = 0.0;
  for (std::size_t k = 0; k + 2 < pos.size(); ++k) {
    jump = std::max(jump, glm::length((pos[k + 2] - pos[k + 1]) - (pos[k + 1] - pos[k])));
    speed += glm::length(pos[k + 1] - pos[k]);
  }
  return jump / (speed / static_cast<double>(pos.size() - 1));
}

}  // namespace

// Four keyframes 5 apart (3-4-5 steps) over 10 frames sit on frames 0, 3, 6 and 9, and those
// frames are the keyframes' cameras bit for bit (up normalised).
TEST(KeyframePath, PassesThroughEveryKeyframeAtItsFrame) {
  const auto keys = parse(R"({"keyframes":[
      {"eye":[0,0,10],"target":[0,0,0],"up":[0,2,0],"fov":40},
      {"eye":[3,4,10],"target":[1,0,0.5],"up":[0.1,1,0],"fov":50},
      {"eye":[6,0,10],"target":[0.25,-1,0],"up":[0,1,0.3],"fov":35},
      {"eye":[6,0,5],"target":[0,0,0],"up":[-0.2,1,0],"fov":60}]})");
  ASSERT_EQ(keys.size(), 4u);
  const KeyframePath p = build(keys, 10);
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_NEAR(p.keyframeFrame(i), 3.0 * static_cast<double>(i), 1e-12) << i;
    const Camera c = p.camera(static_cast<int>(3 * i));
    EXPECT_EQ(c.eye, keys[i].eye) << i;
    EXPECT_EQ(c.target, keys[i].target) << i;
    EXPECT_EQ(c.up, glm::normalize(keys[i].up)) << i;
    EXPECT_EQ(c.fov_deg, keys[i].fov_deg) << i;
  }
  // Between keyframes the camera is neither end.
  EXPECT_NE(p.camera(1).eye, keys[0].eye);
  EXPECT_NE(p.camera(1).eye, keys[1].eye);
  // Uneven segments: the first and last frames are still the first and last keyframes exactly.
  const auto uneven = parse(R"({"keyframes":[{"eye":[0,0,10],"target":[0,0,0]},
      {"eye":[0.7,0.1,9],"target":[0,0.3,0]},{"eye":[5.1,3.3,2.9],"target":[0,0,0]}]})");
  for (int n : {2, 7, 100}) {
    const KeyframePath q = build(uneven, n);
    EXPECT_EQ(q.camera(0).eye, uneven[0].eye) << n;
    EXPECT_EQ(q.camera(n - 1).eye, uneven[2].eye) << n;
    EXPECT_EQ(q.camera(n - 1).target, uneven[2].target) << n;
  }
}

// A zig-zag of uneven segments: the eye's and the target's finite-difference velocity does not
// jump at the keyframes (a polyline through the same eyes jumps by more than the speed), the speed
// stays near its mean (the times are the eye-path length), and the fov changes smoothly.
TEST(KeyframePath, IsC1AtKeyframesOfAZigZag) {
  const auto keys = parse(R"({"keyframes":[
      {"eye":[0,0,20],"target":[0,0,0],"fov":30},
      {"eye":[4,3,20],"target":[1,0,0],"fov":50},
      {"eye":[6,0,20],"target":[2,1,0],"fov":40},
      {"eye":[14,6,20],"target":[3,0,0],"fov":45},
      {"eye":[16,0,20],"target":[4,1,0],"fov":30}]})");
  const int n = 2001;
  const KeyframePath p = build(keys, n);
  std::vector<glm::dvec3> eye, target, fov, polyline;
  for (int k = 0; k < n; ++k) {
    const Camera c = p.camera(k);
    eye.push_back(c.eye);
    target.push_back(c.target);
    fov.push_back(glm::dvec3(c.fov_deg * 0.1, static_cast<double>(k) * 0.01, 0.0));  // a curve (k, fov)
  }
  // The polyline through the same eyes at the same frames: what C0 interpolation would give.
  for (int k = 0; k < n; ++k) {
    std::size_t i = 0;
    while (i + 2 < keys.size() && p.keyframeFrame(i + 1) <= k) ++i;
    const double u = (k - p.keyframeFrame(i)) / (p.keyframeFrame(i + 1) - p.keyframeFrame(i));
    polyline.push_back(keys[i].eye + (keys[i + 1].eye - keys[i].eye) * u);
  }
  const double jEye = maxVelocityJump(eye), jTarget = maxVelocityJump(target), jFov = maxVelocityJump(fov);
  const double jPoly = maxVelocityJump(polyline);
  std::printf("velocity jump / mean speed: eye %.6f, target %.6f, fov %.6f; polyline %.3f\n", jEye, jTarget, jFov, jPoly);
  EXPECT_GT(jPoly, 1.0);  // the measure sees a corner
  EXPECT_LT(jEye, 0.02);
  EXPECT_LT(jTarget, 0.02);
  EXPECT_LT(jFov, 0.02);
  // Each segment's frames are in proportion to its eye travel, so the segments' mean speeds agree
  // (uniform times would give the 10-long segment 2.8 times the speed of the 3.6-long one).
  double lo = 1e300, hi = 0.0;
  for (std::size_t i = 0; i + 1 < keys.size(); ++i) {
    const int a = static_cast<int>(std::lround(p.keyframeFrame(i))), b = static_cast<int>(std::lround(p.keyframeFrame(i + 1)));
    double arc = 0.0;
    for (int k = a; k < b; ++k) arc += glm::length(eye[k + 1] - eye[k]);
    lo = std::min(lo, arc / (b - a));
    hi = std::max(hi, arc / (b - a));
  }
  std::printf("mean eye speed per segment: %.5f .. %.5f\n", lo, hi);
  EXPECT_LT(hi / lo, 1.25);
}

// Keyframes without up and fov take the base camera's (the command line's --up / up axis and
// --fov); the rest of the camera (image size) is the base's.
TEST(KeyframePath, DefaultsForUpAndFov) {
  const auto keys = parse(R"({"keyframes":[{"eye":[0,0,10],"target":[0,0,0]},
      {"eye":[10,0,0],"target":[0,0,0],"up":[0,0,3],"fov":70}]})");
  ASSERT_EQ(keys.size(), 2u);
  EXPECT_FALSE(keys[0].has_up);
  EXPECT_FALSE(keys[0].has_fov);
  EXPECT_TRUE(keys[1].has_up);
  EXPECT_TRUE(keys[1].has_fov);
  Camera base;
  base.up = glm::dvec3(0, 5, 0);
  base.fov_deg = 25.0;
  base.width = 123;
  base.height = 45;
  const KeyframePath p = build(keys, 3, base);
  const Camera a = p.camera(0), b = p.camera(2);
  EXPECT_EQ(a.up, glm::dvec3(0, 1, 0));
  EXPECT_EQ(a.fov_deg, 25.0);
  EXPECT_EQ(b.up, glm::dvec3(0, 0, 1));
  EXPECT_EQ(b.fov_deg, 70.0);
  EXPECT_EQ(a.width, 123u);
  EXPECT_EQ(p.camera(1).height, 45u);
  EXPECT_NEAR(glm::length(p.camera(1).up), 1.0, 1e-12);
  EXPECT_GT(p.camera(1).fov_deg, 25.0);
  EXPECT_LT(p.camera(1).fov_deg, 70.0);
}

// One keyframe is a static camera; one frame is the first keyframe; two keyframes are a straight
// line at constant speed.
TEST(KeyframePath, OneKeyframeOneFrameTwoKeyframes) {
  const auto one = parse(R"({"keyframes":[{"eye":[1,2,3],"target":[0,0,0],"fov":30}]})");
  const KeyframePath p = build(one, 5);
  for (int k = 0; k < 5; ++k) {
    EXPECT_EQ(p.camera(k).eye, glm::dvec3(1, 2, 3)) << k;
    EXPECT_EQ(p.camera(k).fov_deg, 30.0) << k;
  }
  const auto two = parse(R"({"keyframes":[{"eye":[0,0,10],"target":[0,0,0]},{"eye":[8,4,2],"target":[2,2,0]}]})");
  EXPECT_EQ(build(two, 1).camera(0).eye, two[0].eye);
  const KeyframePath line = build(two, 9);
  for (int k = 0; k < 9; ++k) {
    const double u = k / 8.0;
    EXPECT_LT(maxNorm(line.camera(k).eye - (two[0].eye + (two[1].eye - two[0].eye) * u)), 1e-12) << k;
    EXPECT_LT(maxNorm(line.camera(k).target - (two[0].target + (two[1].target - two[0].target) * u)), 1e-12) << k;
  }
}

// A value repeated at neighbouring keyframes stays exactly still over that segment (the eye stops
// while the target pans; the segment still takes time); the fov never leaves the range of its two
// keyframes, even next to the 179-degree limit.
TEST(KeyframePath, HoldsRepeatedValuesAndKeepsTheFovInRange) {
  const auto keys = parse(R"({"keyframes":[
      {"eye":[0,0,10],"target":[0,0,0],"fov":30},
      {"eye":[5,0,10],"target":[0,0,0],"fov":179},
      {"eye":[5,0,10],"target":[3,0,0],"fov":20},
      {"eye":[9,0,7],"target":[3,0,0],"fov":179}]})");
  const int n = 301;
  const KeyframePath p = build(keys, n);
  // Segment durations: 5, the mean 5 (the eye holds), 5: keyframes on frames 0, 100, 200, 300.
  EXPECT_NEAR(p.keyframeFrame(1), 100.0, 1e-9);
  EXPECT_NEAR(p.keyframeFrame(2), 200.0, 1e-9);
  for (int k = 100; k <= 200; ++k) EXPECT_EQ(p.camera(k).eye, glm::dvec3(5, 0, 10)) << k;
  for (int k = 0; k <= 100; ++k) EXPECT_EQ(p.camera(k).target, glm::dvec3(0, 0, 0)) << k;
  EXPECT_GT(p.camera(150).target.x, 0.0);
  EXPECT_LT(p.camera(150).target.x, 3.0);
  for (int k = 0; k < n; ++k) {
    const std::size_t i = static_cast<std::size_t>(std::min(k / 100, 2));
    const double a = keys[i].fov_deg, b = keys[i + 1].fov_deg;
    EXPECT_GE(p.camera(k).fov_deg, std::min(a, b) - 1e-9) << k;
    EXPECT_LE(p.camera(k).fov_deg, std::max(a, b) + 1e-9) << k;
  }
  // When no eye moves every segment lasts the same (uniform times).
  const auto pan = parse(R"({"keyframes":[{"eye":[0,0,5],"target":[0,0,0]},{"eye":[0,0,5],"target":[1,0,0]},
      {"eye":[0,0,5],"target":[1,1,0]}]})");
  EXPECT_NEAR(build(pan, 11).keyframeFrame(1), 5.0, 1e-12);
}

// The root may carry "format", "version" and "extras"; keyframes "extras".
TEST(KeyframePath, AcceptsFormatVersionAndExtras) {
  const auto keys = parse(R"({"format":"svo-camera-path","version":1,"extras":{"by":"me","deep":[[1]]},
      "keyframes":[{"eye":[0,0,1],"target":[0,0,0],"extras":"note"}]})");
  EXPECT_EQ(keys.size(), 1u);
}

// Every malformed file: InvalidFile, "p.json: <where>: <reason>", nothing returned.
TEST(KeyframePath, RejectsMalformedFiles) {
  const std::string k0 = R"({"eye":[0,0,1],"target":[0,0,0]})";
  auto with = [&](const std::string& key) { return R"({"keyframes":[)" + k0 + "," + key + "]}"; };
  const struct {
    std::string text, expect;
  } cases[] = {
      {"not json", "p.json: not valid JSON"},
      {R"({"keyframes":[)" + k0, "p.json: not valid JSON"},
      {"[1,2]", "p.json: (root): must be a JSON object, not an array"},
      {"{}", "p.json: keyframes: is required"},
      {R"({"keyframes":{}})", "p.json: keyframes: must be an array, not an object"},
      {R"({"keyframes":[]})", "p.json: keyframes: is empty (a path needs at least 1 keyframe)"},
      {R"({"keyframes":[3]})", "p.json: keyframes[0]: must be an object, not an integer"},
      {with(R"({"target":[0,0,0]})"), "p.json: keyframes[1].eye: is required"},
      {with(R"({"eye":[0,0,1]})"), "p.json: keyframes[1].target: is required"},
      {with(R"({"eye":[0,0],"target":[0,0,0]})"), "p.json: keyframes[1].eye: has 2 values, not 3"},
      {with(R"({"eye":[0,0,1,1],"target":[0,0,0]})"), "p.json: keyframes[1].eye: has 4 values, not 3"},
      {with(R"({"eye":[0,0,1],"target":[0,0,0],"up":[0,1]})"), "p.json: keyframes[1].up: has 2 values, not 3"},
      {with(R"({"eye":"0,0,1","target":[0,0,0]})"), "p.json: keyframes[1].eye: must be an array of 3 numbers, not a string"},
      {with(R"({"eye":[0,"0",1],"target":[0,0,0]})"), "p.json: keyframes[1].eye[1]: must be a number, not a string"},
      // JSON has no infinities: a number beyond double range is refused by the parser.
      {with(R"({"eye":[0,0,1e999],"target":[0,0,0]})"), "p.json: not valid JSON ("},
      {with(R"({"eye":[0,0,1],"target":[NaN,0,0]})"), "p.json: not valid JSON ("},
      {with(R"({"eye":[0,0,1],"target":[1e31,0,0]})"), "p.json: keyframes[1].target[0]: is beyond +-1e30"},
      {with(R"({"eye":[1,2,3],"target":[1,2,3]})"), "p.json: keyframes[1]: eye and target coincide"},
      {with(R"({"eye":[0,0,1],"target":[0,0,0],"up":[0,0,2]})"),
       "p.json: keyframes[1]: up vector is parallel to the view direction"},
      {with(R"({"eye":[0,0,1],"target":[0,0,0],"up":[0,0,0]})"), "p.json: keyframes[1]: up vector is zero"},
      {with(R"({"eye":[0,0,1],"target":[0,0,0],"fov":0})"), "p.json: keyframes[1].fov: must be between 0.01 and 179"},
      {with(R"({"eye":[0,0,1],"target":[0,0,0],"fov":180})"), "p.json: keyframes[1].fov: must be between 0.01 and 179"},
      {with(R"({"eye":[0,0,1],"target":[0,0,0],"fov":"wide"})"),
       "p.json: keyframes[1].fov: must be a number of degrees, not a string"},
      {with(R"({"eye":[0,0,1],"target":[0,0,0],"fvo":45})"), "p.json: keyframes[1]: unknown key 'fvo'"},
      {R"({"keyframes":[)" + k0 + R"(],"frames":10})", "p.json: (root): unknown key 'frames'"},
      {with(R"({"eye":[0,0,1],"target":[0,0,0],"fov":30,"fov":60})"), "p.json: keyframes[1]: duplicate key 'fov'"},
      {R"({"keyframes":[)" + k0 + R"(],"keyframes":[)" + k0 + "]}", "p.json: (root): duplicate key 'keyframes'"},
      {R"({"format":"svo-scene","keyframes":[)" + k0 + "]}", "p.json: format: must be \"svo-camera-path\""},
      {R"({"version":2,"keyframes":[)" + k0 + "]}", "p.json: version: 2 is not supported"},
      {R"({"extras":)" + std::string(40, '[') + std::string(40, ']') + R"(,"keyframes":[)" + k0 + "]}",
       "p.json: JSON nested deeper than 32 levels"},
  };
  for (const auto& c : cases) {
    std::vector<CameraKeyframe> out(2);
    const Error e = parseCameraKeyframes(c.text, "p.json", &out);
    EXPECT_EQ(e.code, ErrorCode::InvalidFile) << c.text;
    EXPECT_EQ(e.message.rfind(c.expect, 0), 0u) << "got: " << e.message << "\nwanted: " << c.expect;
    EXPECT_TRUE(out.empty()) << c.text;
  }
}

// The path itself: a keyframe whose default up lies along its view, and a frame where the
// interpolation gives a bad camera, are errors naming the keyframe or the frame.
TEST(KeyframePath, RejectsBadCamerasOfThePath) {
  KeyframePath p;
  Camera base;  // up +y
  const auto down = parse(R"({"keyframes":[{"eye":[0,10,0],"target":[0,0,0]}]})");
  Error e = KeyframePath::make(down, base, 3, "p.json", &p);
  EXPECT_EQ(e.code, ErrorCode::InvalidFile);
  EXPECT_EQ(e.message.rfind("p.json: keyframes[0]: up vector is parallel to the view direction", 0), 0u) << e.message;
  EXPECT_NE(e.message.find("default"), std::string::npos) << e.message;
  base.up = glm::dvec3(0, 0, 1);
  EXPECT_FALSE(KeyframePath::make(down, base, 3, "p.json", &p)) << "another default up is fine";
  // The eye and the target swap places: they meet in the middle frame.
  const auto swap = parse(R"({"keyframes":[{"eye":[0,0,0],"target":[2,0,0]},{"eye":[2,0,0],"target":[0,0,0]}]})");
  e = KeyframePath::make(swap, base, 3, "p.json", &p);
  EXPECT_EQ(e.code, ErrorCode::InvalidFile);
  EXPECT_EQ(e.message.rfind("p.json: frame 1 (between keyframes 0 and 1): eye and target coincide", 0), 0u) << e.message;
  EXPECT_FALSE(KeyframePath::make(swap, base, 2, "p.json", &p)) << "no frame in the middle";
  EXPECT_EQ(KeyframePath::make({}, base, 2, "p.json", &p).code, ErrorCode::InvalidArgument);
  EXPECT_EQ(KeyframePath::make(swap, base, 0, "p.json", &p).code, ErrorCode::InvalidArgument);
}

TEST(KeyframePath, ReadsFilesAndReportsUnreadableOnes) {
  const std::string dir = ::testing::TempDir() + "svo_keyframes_" + std::to_string(::getpid());
  ::mkdir(dir.c_str(), 0755);
  const std::string good = dir + "/good.json";
  std::ofstream(good) << R"({"keyframes":[{"eye":[0,0,1],"target":[0,0,0]}]})";
  std::vector<CameraKeyframe> keys;
  EXPECT_FALSE(readCameraKeyframes(good, &keys));
  EXPECT_EQ(keys.size(), 1u);
  Error e = readCameraKeyframes(dir + "/missing.json", &keys);
  EXPECT_EQ(e.code, ErrorCode::IoError);
  EXPECT_EQ(e.message.rfind(dir + "/missing.json: cannot open for reading", 0), 0u) << e.message;
  EXPECT_TRUE(keys.empty());
  e = readCameraKeyframes(dir, &keys);
  EXPECT_EQ(e.code, ErrorCode::IoError);
  const std::string bad = dir + "/bad.json";
  std::ofstream(bad) << R"({"keyframes":[]})";
  e = readCameraKeyframes(bad, &keys);
  EXPECT_EQ(e.code, ErrorCode::InvalidFile);
  EXPECT_EQ(e.message.rfind(bad + ": keyframes: is empty", 0), 0u) << e.message;
  std::remove(good.c_str());
  std::remove(bad.c_str());
  ::rmdir(dir.c_str());
}

// formats/svo-camera-path.schema.json states the reader's rules: the same keys, the same required
// ones, the same limits.
TEST(KeyframePath, SchemaMatchesTheReader) {
  std::ifstream in(SVO_FORMATS_DIR "/svo-camera-path.schema.json");
  ASSERT_TRUE(in) << SVO_FORMATS_DIR "/svo-camera-path.schema.json";
  const nlohmann::json s = nlohmann::json::parse(in);
  auto keys = [](const nlohmann::json& o) {
    std::vector<std::string> k;
    for (auto it = o.begin(); it != o.end(); ++it) k.push_back(it.key());
    std::sort(k.begin(), k.end());
    return k;
  };
  using V = std::vector<std::string>;
  EXPECT_EQ(s["required"], nlohmann::json(V{"keyframes"}));
  EXPECT_EQ(s["additionalProperties"], false);
  EXPECT_EQ(keys(s["properties"]), (V{"extras", "format", "keyframes", "version"}));
  EXPECT_EQ(s["properties"]["format"]["const"], "svo-camera-path");
  EXPECT_EQ(s["properties"]["version"]["const"], 1);
  const nlohmann::json& k = s["properties"]["keyframes"];
  EXPECT_EQ(k["minItems"], 1);
  EXPECT_EQ(k["maxItems"], kMaxCameraKeyframes);
  EXPECT_EQ(k["items"]["required"], nlohmann::json(V{"eye", "target"}));
  EXPECT_EQ(k["items"]["additionalProperties"], false);
  EXPECT_EQ(keys(k["items"]["properties"]), (V{"extras", "eye", "fov", "target", "up"}));
  EXPECT_EQ(k["items"]["properties"]["fov"]["minimum"].get<double>(), kCameraPathMinFov);
  EXPECT_EQ(k["items"]["properties"]["fov"]["maximum"].get<double>(), kCameraPathMaxFov);
  const nlohmann::json& v = s["$defs"]["vec3"];
  EXPECT_EQ(v["minItems"], 3);
  EXPECT_EQ(v["maxItems"], 3);
  EXPECT_EQ(v["items"]["minimum"].get<double>(), -kCameraPathMaxCoordinate);
  EXPECT_EQ(v["items"]["maximum"].get<double>(), kCameraPathMaxCoordinate);
  EXPECT_NE(s["description"].get<std::string>().find(std::to_string(kCameraPathMaxBytes) + " bytes"), std::string::npos);
  EXPECT_NE(s["description"].get<std::string>().find(std::to_string(kMaxCameraKeyframes) + " keyframes"), std::string::npos);
}
