// Scene files (svo/runtime/scene_file.h): write/read round trip, loading into a Scene with
// shared objects and relative paths, and one clean error per kind of malformed input, each
// naming the file and the JSON path.
#include "shapes.h"
#include "svo/runtime/scene_file.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

using namespace svo;
using namespace svo::runtime;
namespace fs = std::filesystem;

namespace {

class SceneFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = ::testing::TempDir() + "svo_scenefile_" + std::to_string(::getpid()) + "_" + info->name();
    fs::remove_all(dir_);
    fs::create_directories(dir_ + "/scenes");
    fs::create_directories(dir_ + "/objs");
    ASSERT_FALSE(format::writeFile(test::sphereShell(16), dir_ + "/objs/sphere.svo"));
    ASSERT_FALSE(format::writeFile(test::solidBox(8), dir_ + "/objs/box.svo"));
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string write(const std::string& name, const std::string& text) {
    const std::string p = dir_ + "/scenes/" + name;
    std::ofstream(p, std::ios::binary) << text;
    return p;
  }
  static std::string read(const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }

  std::string dir_;
};

// A valid file around one instance entry (`inst`), with objects "s" and "b".
std::string withInstance(const std::string& inst) {
  return R"({"format":"svo-scene","version":1,"objects":[{"name":"s","file":"../objs/sphere.svo"},)"
         R"({"name":"b","file":"../objs/box.svo"}],"instances":[{"object":"s"},{"object":"b"},{"object":"s"},)" +
         inst + "]}";
}

Transform sample(float angle, float sx, float tx) {
  // A rotation about z by `angle` radians with a non-uniform scale and a translation, written
  // out so that the numbers are not all short decimals.
  Transform t;
  const float c = std::cos(angle), s = std::sin(angle);
  t.m[0] = c * sx, t.m[1] = s * sx, t.m[2] = 0;
  t.m[4] = -s * 0.7f, t.m[5] = c * 0.7f, t.m[6] = 0;
  t.m[8] = 0, t.m[9] = 0, t.m[10] = 1.3f;
  t.m[12] = tx, t.m[13] = -2.5f, t.m[14] = 0.1f;
  return t;
}

}  // namespace

TEST_F(SceneFileTest, RoundTripIsExactAndDeterministic) {
  SceneFileDescription d;
  d.objects = {{"sphere", "../objs/sphere.svo"}, {"box", dir_ + "/objs/box.svo"}};  // relative and absolute
  d.instances.push_back({0, Transform{}, 1, true});
  d.instances.push_back({1, sample(0.3f, 2.0f, 10.0f), 7, true});
  d.instances.push_back({0, sample(-1.1f, 0.25f, -3.125f), 4000000000u, false});
  const std::string path = dir_ + "/scenes/a.json";
  ASSERT_TRUE(writeSceneFile(path, d).ok());

  SceneFileDescription back;
  const Error re = readSceneFileDescription(path, &back);
  ASSERT_TRUE(re.ok()) << re.message;
  ASSERT_EQ(back.objects.size(), 2u);
  EXPECT_EQ(back.objects[0].name, "sphere");
  EXPECT_EQ(back.objects[1].file, d.objects[1].file);
  ASSERT_EQ(back.instances.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(back.instances[i].object, d.instances[i].object);
    EXPECT_EQ(back.instances[i].id, d.instances[i].id);
    EXPECT_EQ(back.instances[i].visible, d.instances[i].visible);
    EXPECT_EQ(std::memcmp(back.instances[i].transform.m, d.instances[i].transform.m, sizeof(float) * 16), 0)
        << "instance " << i << ": every float reads back bit-identical";
  }
  // Writing what was read gives the same bytes.
  const std::string path2 = dir_ + "/scenes/b.json";
  ASSERT_TRUE(writeSceneFile(path2, back).ok());
  EXPECT_EQ(read(path), read(path2));
  EXPECT_NE(read(path).find("{\"object\": \"sphere\", \"id\": 1}"), std::string::npos)
      << "the identity transform and visible = true are omitted:\n" << read(path);

  Scene scene;
  SceneFileInfo info;
  const Error le = loadSceneFile(path, &scene, &info);
  ASSERT_TRUE(le.ok()) << le.message;
  EXPECT_EQ(scene.objectCount(), 2u);
  EXPECT_EQ(scene.instanceCount(), 3u);
  EXPECT_EQ(info.distinct_files, 2u);
  ASSERT_EQ(info.instance_handles.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    const InstanceRecord& r = scene.instance(info.instance_handles[i]);
    EXPECT_EQ(r.object, info.object_handles[d.instances[i].object]);
    EXPECT_EQ(r.user_id, d.instances[i].id);
    EXPECT_EQ(r.visible, d.instances[i].visible);
    EXPECT_EQ(std::memcmp(r.to_world.m, d.instances[i].transform.m, sizeof(float) * 16), 0);
  }
  EXPECT_EQ(info.resolved_files[0], dir_ + "/scenes/../objs/sphere.svo");
  EXPECT_EQ(info.resolved_files[1], dir_ + "/objs/box.svo");
}

TEST_F(SceneFileTest, DefaultsAndSharedFiles) {
  // Object paths resolve against the scene file's directory, not the working directory; two
  // names for one file open it once.
  const std::string path = write("s.json", R"({"format":"svo-scene","version":1,
    "objects":[{"name":"a","file":"../objs/sphere.svo"},{"name":"b","file":"./../objs//sphere.svo"},
               {"name":"c","file":"../objs/box.svo","extras":{"note":"ignored"}}],
    "instances":[{"object":"b"},{"object":"a","id":0},{"object":"c","visible":false}],
    "extras":[1,2,3]})");
  Scene scene;
  SceneFileInfo info;
  const Error e = loadSceneFile(path, &scene, &info);
  ASSERT_TRUE(e.ok()) << e.message;
  EXPECT_EQ(info.distinct_files, 2u);
  EXPECT_EQ(scene.objectPtr(info.object_handles[0]).get(), scene.objectPtr(info.object_handles[1]).get());
  EXPECT_NE(scene.objectPtr(info.object_handles[0]).get(), scene.objectPtr(info.object_handles[2]).get());
  EXPECT_EQ(info.description.instances[0].id, 1u) << "default id: the instance's index + 1";
  EXPECT_EQ(info.description.instances[1].id, 0u);
  EXPECT_EQ(info.description.instances[2].id, 3u);
  EXPECT_TRUE(info.description.instances[0].transform.isIdentity());
  EXPECT_TRUE(info.description.instances[0].visible);
  EXPECT_FALSE(scene.instance(info.instance_handles[2]).visible);

  // An empty scene is valid.
  Scene empty;
  const Error ee = loadSceneFile(write("e.json", R"({"format":"svo-scene","version":1,"objects":[],"instances":[]})"), &empty);
  ASSERT_TRUE(ee.ok()) << ee.message;
  EXPECT_EQ(empty.instanceCount(), 0u);
}

TEST_F(SceneFileTest, MalformedFilesFailWithFileAndJsonPath) {
  struct Case {
    const char* label;
    std::string text;
    const char* where;  // expected in the message after the file name
    const char* why;
  };
  const std::string obj = R"("objects":[{"name":"s","file":"../objs/sphere.svo"}])";
  const std::string hdr = R"({"format":"svo-scene","version":1,)";
  const std::string ident = "1,0,0,0, 0,1,0,0, 0,0,1,0, ";
  const std::vector<Case> cases = {
      {"not json", "{\"format\": svo", "", "not valid JSON"},
      {"empty", "", "", "not valid JSON"},
      {"root array", "[1,2]", "(root)", "must be a JSON object, not an array"},
      {"no format", R"({"version":1,"objects":[],"instances":[]})", "format", "is required"},
      {"other format", R"({"format":"gltf","version":1,"objects":[],"instances":[]})", "format", "svo-scene"},
      {"version 2", R"({"format":"svo-scene","version":2,"objects":[],"instances":[]})", "version", "2 is not supported"},
      {"version string", R"({"format":"svo-scene","version":"1","objects":[],"instances":[]})", "version",
       "must be an integer, not a string"},
      {"unknown root key", hdr + obj + R"(,"instances":[],"camera":{}})", "(root)", "unknown key 'camera'"},
      {"no objects", hdr + R"("instances":[]})", "objects", "is required"},
      {"objects object", hdr + R"("objects":{},"instances":[]})", "objects", "must be an array, not an object"},
      {"object not object", hdr + R"("objects":[3],"instances":[]})", "objects[0]", "must be an object, not an integer"},
      {"object name missing", hdr + R"("objects":[{"file":"x.svo"}],"instances":[]})", "objects[0].name", "is required"},
      {"object name number", hdr + R"("objects":[{"name":5,"file":"x.svo"}],"instances":[]})", "objects[0].name",
       "must be a string, not an integer"},
      {"object file empty", hdr + R"("objects":[{"name":"a","file":""}],"instances":[]})", "objects[0].file",
       "must not be empty"},
      {"object key typo", hdr + R"("objects":[{"name":"a","fiel":"x.svo"}],"instances":[]})", "objects[0]",
       "unknown key 'fiel'"},
      {"duplicate names",
       hdr + R"("objects":[{"name":"a","file":"x.svo"},{"name":"a","file":"y.svo"}],"instances":[]})",
       "objects[1].name", "'a' is also the name of objects[0]"},
      {"no instances", hdr + obj + "}", "instances", "is required"},
      {"instance not object", hdr + obj + R"(,"instances":[{"object":"s"},"s"]})", "instances[1]",
       "must be an object, not a string"},
      {"instance without object", hdr + obj + R"(,"instances":[{"id":3}]})", "instances[0].object", "is required"},
      {"unknown object", withInstance(R"({"object":"engine"})"), "instances[3].object",
       "'engine' is not the name of an object"},
      {"transform short", withInstance(R"({"object":"s","transform":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0]})"),
       "instances[3].transform", "has 15 values, not 16"},
      {"transform not array", withInstance(R"({"object":"s","transform":"identity"})"), "instances[3].transform",
       "must be an array of 16 numbers"},
      {"transform string element", withInstance(R"({"object":"s","transform":[)" + ident + R"("0",0,0,1]})"),
       "instances[3].transform[12]", "must be a number, not a string"},
      {"transform overflow", withInstance(R"({"object":"s","transform":[)" + ident + "1e400,0,0,1]}"), "",
       "number overflow"},
      {"transform beyond float", withInstance(R"({"object":"s","transform":[)" + ident + "1e39,0,0,1]}"),
       "instances[3].transform[12]", "outside the range of a float"},
      {"transform projective", withInstance(R"({"object":"s","transform":[1,0,0,0, 0,1,0,0, 0,0,1,0.5, 0,0,0,1]})"),
       "instances[3].transform", "not affine"},
      {"transform w", withInstance(R"({"object":"s","transform":[)" + ident + "0,0,0,2]}"), "instances[3].transform",
       "not affine"},
      {"transform singular", withInstance(R"({"object":"s","transform":[1,0,0,0, 0,0,0,0, 0,0,1,0, 0,0,0,1]})"),
       "instances[3].transform", ""},
      {"id negative", withInstance(R"({"object":"s","id":-1})"), "instances[3].id", "must be an integer in [0, 4294967295]"},
      {"id fraction", withInstance(R"({"object":"s","id":1.5})"), "instances[3].id", "must be an integer"},
      {"id too large", withInstance(R"({"object":"s","id":4294967296})"), "instances[3].id", "must be an integer"},
      {"visible string", withInstance(R"({"object":"s","visible":"yes"})"), "instances[3].visible",
       "must be true or false, not a string"},
      // nlohmann::json would keep the last value silently, other readers the first.
      {"duplicate root key", hdr + obj + R"(,"instances":[],"version":1})", "(root)", "duplicate key 'version'"},
      {"duplicate instance key", withInstance(R"({"object":"s","id":3,"id":4})"), "instances[3]",
       "duplicate key 'id'"},
      {"duplicate key in extras",
       hdr + obj + R"(,"instances":[],"extras":{"a":[0,{"b":1},{"c":1,"c":2}]}})", "extras.a[2]",
       "duplicate key 'c'"},
      {"deep nesting", hdr + obj + R"(,"instances":[],"extras":)" + std::string(100, '[') + std::string(100, ']') + "}",
       "", "nested deeper"},
  };
  for (const Case& c : cases) {
    const std::string path = write("bad.json", c.text);
    SceneFileDescription d;
    d.objects.push_back({"stale", "stale.svo"});
    const Error e = readSceneFileDescription(path, &d);
    EXPECT_EQ(e.code, ErrorCode::InvalidFile) << c.label << ": " << e.message;
    const std::string expect = path + ": " + c.where;
    EXPECT_EQ(e.message.rfind(expect, 0), 0u) << c.label << ": '" << e.message << "' should start with '" << expect << "'";
    EXPECT_NE(e.message.find(c.why), std::string::npos) << c.label << ": '" << e.message << "' should say '" << c.why << "'";
    EXPECT_TRUE(d.objects.empty()) << c.label << ": *out is left empty";
    Scene scene;
    const Error le = loadSceneFile(path, &scene);
    EXPECT_EQ(le.code, ErrorCode::InvalidFile) << c.label;
    EXPECT_EQ(le.message, e.message) << c.label;
  }
}

TEST_F(SceneFileTest, ObjectFilesMissingOrInvalid) {
  std::ifstream src(std::string(SVO_TEST_DATA_DIR) + "/truncated.svo", std::ios::binary);
  std::ofstream(dir_ + "/objs/truncated.svo", std::ios::binary) << src.rdbuf();
  struct Case {
    const char* file;
    ErrorCode code;
  };
  for (const Case& c : {Case{"../objs/missing.svo", ErrorCode::IoError}, Case{"../objs/truncated.svo", ErrorCode::InvalidFile},
                        Case{"../objs", ErrorCode::IoError}}) {
    const std::string path = write("o.json", std::string(R"({"format":"svo-scene","version":1,"objects":[)") +
                                                 R"({"name":"ok","file":"../objs/box.svo"},{"name":"engine","file":")" +
                                                 c.file + R"("}],"instances":[{"object":"ok"}]})");
    Scene scene;
    SceneFileInfo info;
    info.distinct_files = 99;
    const Error e = loadSceneFile(path, &scene, &info);
    EXPECT_EQ(e.code, c.code) << c.file << ": " << e.message;
    EXPECT_EQ(e.message.rfind(path + ": objects[1] ('engine'): ", 0), 0u) << e.message;
    EXPECT_NE(e.message.find(std::string("scenes/") + c.file), std::string::npos) << "names the .svo file: " << e.message;
    EXPECT_EQ(scene.instanceCount(), 0u) << "*out unchanged";
    EXPECT_EQ(info.distinct_files, 99u) << "*info unchanged";
  }
}

TEST_F(SceneFileTest, SceneFileItselfUnreadable) {
  Scene scene;
  Error e = loadSceneFile(dir_ + "/scenes/nope.json", &scene);
  EXPECT_EQ(e.code, ErrorCode::IoError);
  EXPECT_NE(e.message.find(dir_ + "/scenes/nope.json: cannot open"), std::string::npos) << e.message;
  e = loadSceneFile(dir_ + "/scenes", &scene);
  EXPECT_EQ(e.code, ErrorCode::IoError);
  EXPECT_NE(e.message.find("is a directory"), std::string::npos) << e.message;
  // Over 256 MiB: refused from its size, before reading (a sparse file costs no disk).
  const std::string big = dir_ + "/scenes/big.json";
  std::ofstream(big) << "{";
  fs::resize_file(big, kSceneFileMaxBytes + 1);
  e = loadSceneFile(big, &scene);
  EXPECT_EQ(e.code, ErrorCode::InvalidFile);
  EXPECT_NE(e.message.find(big + ": 268435457 bytes exceed the scene file limit"), std::string::npos) << e.message;
}

TEST_F(SceneFileTest, CountLimits) {
  // One more instance than the limit, each the smallest JSON value: refused while parsing (the
  // values are not stored), naming the limit.
  std::string text = R"({"format":"svo-scene","version":1,"objects":[],"instances":[)";
  text.reserve(text.size() + 2 * (kSceneFileMaxInstances + 1) + 4);
  for (std::size_t i = 0; i <= kSceneFileMaxInstances; ++i) text += i ? ",0" : "0";
  text += "]}";
  SceneFileDescription d;
  Error e = parseSceneFile(text, "many.json", &d);
  EXPECT_EQ(e.code, ErrorCode::InvalidFile);
  EXPECT_EQ(e.message, "many.json: instances: more than 16777216 instances (the limit)");

  std::string objs = R"({"format":"svo-scene","version":1,"instances":[],"objects":[)";
  for (std::size_t i = 0; i <= kSceneFileMaxObjects; ++i) objs += i ? ",0" : "0";
  objs += "]}";
  e = parseSceneFile(objs, "objs.json", &d);
  EXPECT_EQ(e.code, ErrorCode::InvalidFile);
  EXPECT_EQ(e.message, "objs.json: objects: more than 65536 objects (the limit)");
}

TEST_F(SceneFileTest, WriterRefusesBadDescriptionsAndLeavesNothing) {
  const std::string path = dir_ + "/scenes/w.json";
  std::ofstream(path) << "previous";
  struct Case {
    const char* label;
    SceneFileDescription d;
  };
  Transform singular;
  singular.m[5] = 0;
  Transform projective;
  projective.m[3] = 1;
  const std::vector<Case> cases = {
      {"empty name", {{{"", "a.svo"}}, {}}},
      {"duplicate name", {{{"a", "a.svo"}, {"a", "b.svo"}}, {}}},
      {"object index", {{{"a", "a.svo"}}, {{1, Transform{}, 1, true}}}},
      {"singular", {{{"a", "a.svo"}}, {{0, singular, 1, true}}}},
      {"projective", {{{"a", "a.svo"}}, {{0, projective, 1, true}}}},
      {"bad utf-8", {{{"a\xff", "a.svo"}}, {}}},
  };
  for (const Case& c : cases) {
    const Error e = writeSceneFile(path, c.d);
    EXPECT_EQ(e.code, ErrorCode::InvalidArgument) << c.label << ": " << e.message;
    EXPECT_EQ(read(path), "previous") << c.label;
  }
  // Unwritable destination: IoError naming it, no temporary left behind.
  SceneFileDescription ok;
  ok.objects.push_back({"a", "a.svo"});
  const std::string nodir = dir_ + "/missing/w.json";
  const Error e = writeSceneFile(nodir, ok);
  EXPECT_EQ(e.code, ErrorCode::IoError);
  EXPECT_NE(e.message.find(nodir), std::string::npos) << e.message;
  std::size_t files = 0;
  for (const auto& entry : fs::directory_iterator(dir_ + "/scenes")) files += entry.is_regular_file() ? 1 : 0;
  EXPECT_EQ(files, 1u) << "only w.json";
}
