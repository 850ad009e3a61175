// The one-process bricked bake (svo/bake/brick.h, bakeBrickedInProcess; docs/BAKE.md "Bricked
// bake"): the plan's triangle files, every brick from its own file, the streaming merge. What it
// holds at a time is the plan's input while the triangle files are written, then one brick's
// triangles and voxels, then the merge's index: never the whole mesh and a brick together.
#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "svo/bake/brick.h"
#include "svo/format/format.h"

namespace svo::bake {
namespace {

std::string hex64(std::uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016" PRIx64, v);
  return buf;
}

// The brick directory of a bake without resume_dir: created beside the output, removed with its
// files when the bake ends (destructor), whatever the outcome. A process killed outright leaves
// it; the next bake of the same output removes those whose <pid> no longer runs, as
// format::StagedFiles does for its temporaries.
class BrickDirectory {
 public:
  BrickDirectory() = default;
  BrickDirectory(const BrickDirectory&) = delete;
  BrickDirectory& operator=(const BrickDirectory&) = delete;
  ~BrickDirectory() {
    if (path_.empty()) return;
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  Error create(const std::string& output) {
    const std::filesystem::path out(output);
    const std::filesystem::path dir = out.has_parent_path() ? out.parent_path() : std::filesystem::path(".");
    const std::string prefix = "." + out.filename().string() + ".bricks.";
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
      const std::string name = entry.path().filename().string();
      if (name.compare(0, prefix.size(), prefix) != 0) continue;
      const std::size_t dot = name.find('.', prefix.size());
      const std::string digits = name.substr(prefix.size(), dot == std::string::npos ? 0 : dot - prefix.size());
      if (digits.empty() || digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos) continue;
      const pid_t pid = static_cast<pid_t>(std::stol(digits));
      if (pid > 0 && pid != getpid() && kill(pid, 0) != 0 && errno == ESRCH) {
        std::error_code rec;
        std::filesystem::remove_all(entry.path(), rec);
      }
    }
    std::string tmpl = (dir / (prefix + std::to_string(getpid()) + ".XXXXXX")).string();
    std::vector<char> buf(tmpl.begin(), tmpl.end());
    buf.push_back('\0');
    if (!mkdtemp(buf.data())) {
      return Error::make(ErrorCode::IoError, output + ": cannot create a brick directory in '" + dir.string() +
                                                 "': " + std::strerror(errno));
    }
    path_ = buf.data();
    return Error::ok();
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// A file read into a buffer of exactly its size (no growth slack: a triangle file is most of what
// a brick holds while it is read).
Error readExact(const std::string& path, std::vector<std::uint8_t>* out) {
  out->clear();
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return Error::make(ErrorCode::IoError, path + ": cannot open: " + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    return Error::make(ErrorCode::IoError, path + ": cannot stat: " + std::strerror(err));
  }
  out->resize(static_cast<std::size_t>(st.st_size));
  std::size_t done = 0;
  while (done < out->size()) {
    const ssize_t got = ::read(fd, out->data() + done, out->size() - done);
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) {
      const int err = got < 0 ? errno : 0;
      ::close(fd);
      out->clear();
      return Error::make(ErrorCode::IoError, path + ": read error" + (err ? std::string(": ") + std::strerror(err) : ""));
    }
    done += static_cast<std::size_t>(got);
  }
  ::close(fd);
  return Error::ok();
}

// FNV-1a 64 of a file's bytes before its last 8, the file's last 8 bytes (its stored checksum)
// and its `tail_size` bytes before those; false when it cannot be read or is shorter.
bool fileChecksum(const std::string& path, std::size_t tail_size, std::uint64_t* computed, std::uint64_t* stored,
                  std::vector<std::uint8_t>* tail) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return false;
  std::vector<std::uint8_t> buf(std::size_t{1} << 20);
  std::vector<std::uint8_t> last;  // the bytes not yet hashed (the file's end is unknown)
  std::uint64_t h = 0xcbf29ce484222325ull;
  const std::size_t keep = tail_size + 8;
  for (;;) {
    const std::size_t got = std::fread(buf.data(), 1, buf.size(), f);
    last.insert(last.end(), buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(got));
    if (last.size() > keep) {
      const std::size_t n = last.size() - keep;
      h = fnv1a64(last.data(), n, h);
      last.erase(last.begin(), last.begin() + static_cast<std::ptrdiff_t>(n));
    }
    if (got < buf.size()) break;
  }
  const bool ok = std::ferror(f) == 0 && last.size() == keep;
  std::fclose(f);
  if (!ok) return false;
  h = fnv1a64(last.data(), tail_size, h);
  *computed = h;
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= std::uint64_t{last[tail_size + static_cast<std::size_t>(i)]} << (8 * i);
  *stored = v;
  tail->assign(last.begin(), last.begin() + static_cast<std::ptrdiff_t>(tail_size));
  return true;
}

std::uint64_t le64(const std::uint8_t* p) {
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= std::uint64_t{p[i]} << (8 * i);
  return v;
}
std::uint32_t le32(const std::uint8_t* p) {
  std::uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= std::uint32_t{p[i]} << (8 * i);
  return v;
}

// Whether the scene file and every triangle file of `plan` in `dir` (stem `stem`) are complete
// and of this plan: checksums, and each trailer's key, index, level, code, count and scene
// checksum (a --resume reuses them instead of writing them again). Every file is read once.
bool triangleFilesComplete(const std::string& dir, const std::string& stem, const BrickPlan& plan,
                           std::uint64_t key, std::vector<std::string>* names, std::string* scene_file) {
  const std::string scene = stem + ".scene.svot";
  std::uint64_t computed = 0, sceneSum = 0;
  std::vector<std::uint8_t> tail;
  // The scene file's key follows its magic and version.
  std::vector<std::uint8_t> head;
  if (readExact((std::filesystem::path(dir) / scene).string(), &head) || head.size() < 8 + 4 + 8 + 8) return false;
  if (fnv1a64(head.data(), head.size() - 8) != le64(head.data() + head.size() - 8) || le64(head.data() + 12) != key) {
    return false;
  }
  sceneSum = le64(head.data() + head.size() - 8);
  std::vector<std::string> out;
  for (std::size_t i = 0; i < plan.codes.size(); ++i) {
    char suffix[32];
    std::snprintf(suffix, sizeof suffix, ".tris-%05zu.svot", i);
    const std::string name = stem + suffix;
    std::uint64_t stored = 0;
    // Trailer: key u64, index u32, level u32, code u64, count u64, scene checksum u64, checksum.
    if (!fileChecksum((std::filesystem::path(dir) / name).string(), 40, &computed, &stored, &tail)) return false;
    if (computed != stored || le64(&tail[0]) != key || le32(&tail[8]) != i || le32(&tail[12]) != plan.level ||
        le64(&tail[16]) != plan.codes[i] || le64(&tail[24]) != plan.triangles[i] || le64(&tail[32]) != sceneSum) {
      return false;
    }
    out.push_back(name);
  }
  *names = std::move(out);
  *scene_file = scene;
  return true;
}

// A brick file in the bake's own temporary directory: no fsync (it lives only as long as the
// bake, and a crash leaves the whole directory to be removed anyway).
Error writePlain(const std::string& path, const std::vector<std::uint8_t>& bytes) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return Error::make(ErrorCode::IoError, path + ": cannot create: " + std::strerror(errno));
  const bool ok = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  const int err = errno;
  if (std::fclose(f) != 0 || !ok) {
    std::remove(path.c_str());
    return Error::make(ErrorCode::IoError, path + ": write failed: " + std::strerror(ok ? errno : err));
  }
  return Error::ok();
}

}  // namespace

Error bakeBrickedInProcess(const BakeOptions& options, const BrickPlan& plan, BrickedBakeSource source,
                           const BrickedBakeSettings& settings, format::StagedFiles* staged, BakeStats* stats,
                           std::uint64_t* file_bytes, std::vector<format::SectionEntry>* sections, Progress* progress) {
  if ((source.scene == nullptr) == (source.ply == nullptr)) {
    return Error::make(ErrorCode::InvalidArgument, "a bricked bake needs exactly one source (a scene or a PLY)");
  }
  const bool resume = !settings.resume_dir.empty();
  const std::uint64_t key = settings.key;
  BrickDirectory scratch;
  std::string dir = settings.resume_dir;
  if (resume) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (!std::filesystem::is_directory(dir)) {
      return Error::make(ErrorCode::IoError, dir + ": cannot create the --resume directory" +
                                                 (ec ? ": " + ec.message() : std::string()));
    }
  } else {
    if (Error e = scratch.create(settings.output)) return e;
    dir = scratch.path();
  }
  const std::string stem = hex64(key);
  const Scene& summary = source.scene ? *source.scene : source.ply->summary();
  MergeSpec spec = mergeSpecFor(options, plan, summary.bounds_min, summary.bounds_max);
  spec.max_nodes_per_level = settings.max_nodes_per_level;
  StreamingMerge merger(spec);
  const std::size_t n = plan.codes.size();
  auto say = [&](const std::string& line) {
    if (settings.info) settings.info(line);
  };

  // The triangle files, written (or, resuming, found complete) before the first brick that is
  // baked; the source is freed right after, so the bricks never share memory with the mesh.
  std::string sceneFile;
  std::vector<std::string> triangleFiles;
  bool haveTriangles = false, wroteTriangles = false;
  auto freeSource = [&] {
    if (source.scene) {
      Scene keep;
      keep.warnings = std::move(source.scene->warnings);
      keep.stats = source.scene->stats;
      keep.bounds_min = source.scene->bounds_min;
      keep.bounds_max = source.scene->bounds_max;
      keep.up_axis = source.scene->up_axis;
      *source.scene = std::move(keep);
    } else {
      source.ply->close();
    }
  };
  auto ensureTriangles = [&]() -> Error {
    if (haveTriangles) return Error::ok();
    if (resume && triangleFilesComplete(dir, stem, plan, key, &triangleFiles, &sceneFile)) {
      say("triangle files reused from " + dir);
    } else {
      BrickSceneInfo info;
      info.key = key;
      const std::size_t buffer = brickTriangleBufferBytes(options.max_memory);
      if (progress) progress->start("triangle files");
      Error e = source.ply ? source.ply->write(plan, info, dir, stem, &sceneFile, &triangleFiles, progress, buffer)
                           : writeBrickTriangleFiles(*source.scene, plan, info, dir, stem, &sceneFile, &triangleFiles,
                                                     buffer);
      if (progress) progress->end();
      if (e) return e;
      wroteTriangles = true;
    }
    haveTriangles = true;
    freeSource();
    return Error::ok();
  };

  std::size_t reused = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (progress && progress->cancelled()) return Error::make(ErrorCode::Cancelled, "interrupted");
    char name[48];
    std::snprintf(name, sizeof name, "%s.%05zu.svob", stem.c_str(), i);
    const std::string file = (std::filesystem::path(dir) / name).string();
    const std::string after = "after brick " + std::to_string(i + 1) + " of " + std::to_string(n) + ": ";
    BrickFileIndex x;
    if (resume) {
      std::error_code ec;
      if (std::filesystem::exists(file, ec)) {
        // A file that fails any check is baked again (and overwritten), with a warning.
        std::uint64_t fileKey = 0;
        std::uint32_t fileIndex = 0;
        Error e = indexBrickFile(file, &x, &fileKey, &fileIndex);
        if (!e && (fileKey != key || fileIndex != i || x.info.code != plan.codes[i])) {
          e = Error::make(ErrorCode::InvalidInput, "another brick");
        }
        if (!e) {
          ++reused;
          if (Error me = merger.add(file, std::move(x))) {
            if (me.code == ErrorCode::OverBudget) me.message = after + me.message;
            return me;
          }
          continue;
        }
        if (progress) progress->warn(file + ": " + e.message + "; baking the brick again");
        x = BrickFileIndex{};
      }
    }
    if (Error e = ensureTriangles()) return e;
    say("brick " + std::to_string(i + 1) + "/" + std::to_string(n) + " (code " + std::to_string(plan.codes[i]) + ", " +
        std::to_string(plan.triangles[i]) + " triangles)");
    std::vector<std::uint8_t> bytes;
    {
      // The brick's Scene from its triangle file and the scene file; their bytes are freed before
      // the bake, the Scene after it.
      Scene brickScene;
      {
        const std::string sf = (std::filesystem::path(dir) / sceneFile).string();
        const std::string tf = (std::filesystem::path(dir) / triangleFiles[i]).string();
        std::vector<std::uint8_t> sceneBytes, triBytes;
        if (Error e = readExact(sf, &sceneBytes)) return e;
        if (Error e = readExact(tf, &triBytes)) return e;
        BrickTriangleExpect expect;
        expect.key = key;
        expect.index = static_cast<std::uint32_t>(i);
        expect.level = plan.level;
        expect.code = plan.codes[i];
        expect.triangles = plan.triangles[i];
        if (Error e = loadBrickScene(sceneBytes.data(), sceneBytes.size(), triBytes.data(), triBytes.size(), expect,
                                     &brickScene)) {
          const bool sceneSide = e.message.rfind("scene file: ", 0) == 0;
          e.message = (sceneSide ? sf : tf) + ": " + e.message + (wroteTriangles ? "" : "; remove it and bake again");
          return e;
        }
      }
      brickScene.bounds_min = spec.bounds_min;
      brickScene.bounds_max = spec.bounds_max;
      BrickResult r;
      if (Error e = bakeBrick(options, brickScene, plan.bake.grid, plan.level, plan.codes[i], &r, progress)) {
        if (e.code != ErrorCode::Cancelled) e.message = "brick " + std::to_string(i) + ": " + e.message;
        return e;
      }
      brickScene = Scene{};
      if (Error e = serializeBrick(r, key, static_cast<std::uint32_t>(i), &bytes)) return e;
    }  // the brick's levels are freed here: only its file's bytes remain until written
    if (resume) {
      if (format::Error e = format::writeFileAtomic(file, bytes.data(), bytes.size())) {
        return Error::make(ErrorCode::IoError, e.message);
      }
    } else if (Error e = writePlain(file, bytes)) {
      return e;
    }
    std::uint64_t fileKey = 0;
    std::uint32_t fileIndex = 0;
    if (Error e = indexBrick(bytes.data(), bytes.size(), &x, &fileKey, &fileIndex)) {
      return Error::make(ErrorCode::Internal, file + ": " + e.message);
    }
    bytes = std::vector<std::uint8_t>();
    if (Error e = merger.add(file, std::move(x))) {
      if (e.code == ErrorCode::OverBudget) e.message = after + e.message;
      return e;
    }
  }
  if (!haveTriangles) freeSource();  // every brick reused
  if (reused > 0) say(std::to_string(reused) + " of " + std::to_string(n) + " bricks reused from " + dir);
  if (Error e = merger.write(settings.output, staged, stats, progress, file_bytes, sections)) return e;
  stats->plan = plan.bake;
  if (resume && haveTriangles) {
    // Done: the brick files stay (a rerun reuses them all), the triangle files are not needed.
    std::error_code ec;
    std::filesystem::remove(std::filesystem::path(dir) / sceneFile, ec);
    for (const std::string& f : triangleFiles) std::filesystem::remove(std::filesystem::path(dir) / f, ec);
  }
  return Error::ok();
}

}  // namespace svo::bake
