// svo/runtime/scene_file.h
// Brief: the scene file (a JSON document, formats/FORMAT.md "Scene files", schema
// formats/svo-scene.schema.json): a list of named objects (.svo files, paths relative to the
// scene file's directory) and a list of instances (object name, column-major affine 4x4
// transform, user id, visibility). Reading validates every value before use and opens each
// distinct .svo file once; writing is atomic (a temporary beside the destination, then a rename).
#pragma once

#include "svo/runtime/error.h"
#include "svo/runtime/scene.h"

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace svo::runtime {

inline constexpr int kSceneFileVersion = 1;  // the "version" this reader and writer use
// Limits against absurd input (each exceeded one is an InvalidFile error naming the limit).
inline constexpr std::uint64_t kSceneFileMaxBytes = std::uint64_t{256} << 20;  // the JSON text
inline constexpr std::size_t kSceneFileMaxInstances = std::size_t{1} << 24;
inline constexpr std::size_t kSceneFileMaxObjects = std::size_t{1} << 16;
inline constexpr std::size_t kSceneFileMaxNameBytes = 1024;  // object names and file paths

struct SceneFileObject {
  std::string name;  // non-empty, unique in the file
  std::string file;  // as written: relative to the scene file's directory, or absolute
};

struct SceneFileInstance {
  std::uint32_t object = 0;  // index into SceneFileDescription::objects
  Transform transform;       // object -> world; must pass Transform::validate()
  std::uint32_t id = 0;      // the user id (renderers write it into instance id buffers)
  bool visible = true;
};

// The file's content, in file order.
struct SceneFileDescription {
  std::vector<SceneFileObject> objects;
  std::vector<SceneFileInstance> instances;
};

// What loadSceneFile() made of the file, parallel to its lists.
struct SceneFileInfo {
  SceneFileDescription description;
  std::vector<std::string> resolved_files;      // per object: the path opened
  std::vector<ObjectHandle> object_handles;     // per object: its handle in the Scene
  std::vector<InstanceHandle> instance_handles;  // per instance: its handle in the Scene
  std::size_t distinct_files = 0;               // .svo files opened (objects naming one file share it)
};

// Reads and checks the JSON of `path` without opening any .svo file: syntax, types, required
// keys, no unknown keys (but "extras"), unique object names, known object references, valid
// transforms, the limits above. Errors: IoError (cannot read the file), InvalidFile (everything
// else); the message names the file and the JSON path ("scene.json: instances[3].transform: the
// last row must be 0 0 0 1"). On failure *out is left empty.
[[nodiscard]] Error readSceneFileDescription(const std::string& path, SceneFileDescription* out);
// The same on text in memory; `name` stands for the file in messages.
[[nodiscard]] Error parseSceneFile(const std::string& text, const std::string& name, SceneFileDescription* out);

// Relative object paths of a scene file at `scene_path` resolve against its directory.
std::string resolveSceneObjectPath(const std::string& scene_path, const std::string& file);

// readSceneFileDescription, then opens every object's file (each distinct resolved file once;
// objects naming the same file share one SvoObject) with SvoObject::open(.., fullValidation)
// and adds the objects and instances to a new Scene, in file order (object k gets handle k,
// instance k handle k), which replaces *out on success. Pass fullValidation = false only for
// files this process wrote or has already validated (object.h). A .svo that cannot be read is
// IoError, one that is not valid InvalidFile; both messages name the scene file, the object
// entry and the .svo file. On failure *out and *info are left unchanged. `info` may be null.
[[nodiscard]] Error loadSceneFile(const std::string& path, Scene* out, SceneFileInfo* info = nullptr,
                                  bool fullValidation = true);

// The JSON text writeSceneFile writes: deterministic (same description, same bytes), one
// object or instance per line, numbers as the shortest decimal that reads back to the same
// float. The identity transform and visible = true are omitted; ids are always written.
// InvalidArgument when the description would not read back (an empty or duplicate name, an
// object index out of range, an invalid transform, over a limit).
[[nodiscard]] Error sceneFileText(const SceneFileDescription& description, std::string* out);
// Writes sceneFileText(description) to `path` atomically: a temporary beside it, fsync,
// rename; on any failure nothing is left behind and an existing file at `path` is untouched.
// The .svo files are not checked (they may be written afterwards). IoError names the path.
[[nodiscard]] Error writeSceneFile(const std::string& path, const SceneFileDescription& description);

}  // namespace svo::runtime
