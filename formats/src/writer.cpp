// The writer: a Tree to bytes in the canonical section order, and an atomic file write.
#include "svo/format/format.h"
#include "format_internal.h"

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <dirent.h>
#include <fcntl.h>
#include <string>
#include <vector>
#include <sys/stat.h>
#include <unistd.h>

namespace svo::format {
namespace detail {

void encodeHeader(const FileHeader& h, std::uint8_t* p) {
  std::memset(p, 0, sizeof(FileHeader));
  std::memcpy(p, h.magic, 8);
  store16(p + 8, h.version_major);
  store16(p + 10, h.version_minor);
  store32(p + 12, h.header_size);
  store64(p + 16, h.file_size);
  store32(p + 24, h.flags);
  store32(p + 28, h.resolution);
  store32(p + 32, h.level_count);
  store32(p + 36, h.section_count);
  store64(p + 40, h.section_table_offset);
  for (int a = 0; a < 3; ++a) {
    storeF32(p + 48 + 4 * a, h.bounds_min[a]);
    storeF32(p + 60 + 4 * a, h.bounds_max[a]);
    storeF32(p + 72 + 4 * a, h.grid_origin[a]);
  }
  storeF32(p + 84, h.voxel_size);
  store64(p + 88, h.leaf_count);
  store64(p + 96, h.node_count);
  store64(p + 104, h.header_checksum);
  std::memcpy(p + 112, h.reserved, 16);
}

void encodeSection(const SectionEntry& e, std::uint8_t* p) {
  store32(p, e.type);
  store32(p + 4, e.level);
  store64(p + 8, e.offset);
  store64(p + 16, e.size);
  store64(p + 24, e.checksum);
}

}  // namespace detail

namespace {
using namespace detail;

// The canonical section table (formats/FORMAT.md "SectionEntry"): offsets and sizes from the
// per-level node counts, Fade sections only with storedFade (the 1.0/1.1 layout); checksums
// left 0. Returns the file size.
std::uint64_t layoutSections(const std::vector<std::uint64_t>& nodes, bool shaped, bool storedFade,
                             std::uint64_t metadataSize, std::vector<SectionEntry>* entries) {
  const std::uint32_t levels = static_cast<std::uint32_t>(nodes.size());
  entries->clear();
  auto add = [&](SectionType type, std::uint32_t level, std::uint64_t size) {
    SectionEntry e{};
    e.type = static_cast<std::uint32_t>(type);
    e.level = level;
    e.size = size;
    entries->push_back(e);
  };
  add(SectionType::Levels, kGlobalLevel, 32ull * levels);
  add(SectionType::Directions, kGlobalLevel, directionsBytes());
  for (std::uint32_t l = 0; l < levels; ++l) {
    const std::uint64_t n = nodes[l];
    const bool leaf = l + 1 == levels;
    if (!leaf) add(SectionType::Masks, l, masksBytes(n));
    if (!leaf) add(SectionType::Ranks, l, ranksBytes(n));
    add(SectionType::Colors, l, colorsBytes(n));
    add(SectionType::Normals, l, normalsBytes(n));
    if (shaped) add(SectionType::Shape, l, shapeBytes(n));
    if (!leaf && storedFade) add(SectionType::Fade, l, fadeBytes(8 * n - nodes[l + 1]));
  }
  add(SectionType::Metadata, kGlobalLevel, metadataSize);
  std::uint64_t cursor = pad32(sizeof(FileHeader) + sizeof(SectionEntry) * entries->size());
  for (SectionEntry& e : *entries) {
    e.offset = cursor;
    cursor += pad32(e.size);
  }
  return cursor;
}

// The Levels section's content (32 bytes per level, zeroed by the caller).
void encodeLevels(const std::vector<std::uint64_t>& nodes, std::uint8_t* p) {
  const std::size_t levels = nodes.size();
  for (std::size_t k = 0; k < levels; ++k) {
    store64(p + 32 * k, nodes[k]);
    store64(p + 32 * k + 8, k + 1 < levels ? 8 * nodes[k] - nodes[k + 1] : 0);
    store32(p + 32 * k + 16, static_cast<std::uint32_t>(k));
  }
}

// The Directions section's content (directionsBytes(), zeroed by the caller).
void encodeDirections(std::uint8_t* p) {
  store32(p, kDirectionSlots);
  store32(p + 4, kDirectionsPerSlot);
  const auto& table = canonicalDirections();
  for (std::size_t k = 0; k < table.size(); ++k)
    for (int c = 0; c < 4; ++c) storeF32(p + 16 + 16 * k + 4 * c, table[k][c]);
}

// The header of a file with `entries` (checksums set), written with its table at `base`
// (128 + 32 * entries bytes); the header checksum last.
void encodeHead(const FileHeader& proto, const std::vector<SectionEntry>& entries, std::uint8_t* base) {
  FileHeader h = proto;
  h.section_count = static_cast<std::uint32_t>(entries.size());
  h.section_table_offset = sizeof(FileHeader);
  h.header_checksum = 0;
  encodeHeader(h, base);
  for (std::size_t s = 0; s < entries.size(); ++s)
    encodeSection(entries[s], base + sizeof(FileHeader) + sizeof(SectionEntry) * s);
  store64(base + 104, svo64(base, sizeof(FileHeader) + sizeof(SectionEntry) * entries.size()));
}

}  // namespace

Error serialize(const Tree& tree, std::vector<std::uint8_t>* out, FadeLayout layout) {
  if (Error e = checkTree(tree)) return e;
  const std::uint32_t levels = static_cast<std::uint32_t>(tree.levels.size());
  const bool shaped = !tree.levels.front().slabs.empty();  // checkTree: all levels or none
  const bool storedFade = layout == FadeLayout::Stored || hasOwnFadeValues(tree);
  std::vector<std::uint64_t> nodes(levels);
  for (std::uint32_t l = 0; l < levels; ++l) nodes[l] = tree.levels[l].nodeCount();
  std::vector<SectionEntry> entries;
  const std::uint64_t fileSize = layoutSections(nodes, shaped, storedFade, tree.metadata.size(), &entries);
  out->assign(fileSize, 0);
  std::uint8_t* base = out->data();

  std::uint64_t nodeTotal = 0;
  for (std::size_t s = 0; s < entries.size(); ++s) {
    std::uint8_t* p = base + entries[s].offset;
    const std::uint32_t l = entries[s].level;
    switch (static_cast<SectionType>(entries[s].type)) {
      case SectionType::Levels:
        encodeLevels(nodes, p);
        for (std::uint32_t k = 0; k < levels; ++k) nodeTotal += nodes[k];
        break;
      case SectionType::Directions:
        encodeDirections(p);
        break;
      case SectionType::Masks:
        std::memcpy(p, tree.levels[l].masks.data(), tree.levels[l].masks.size());
        break;
      case SectionType::Ranks: {
        const auto& m = tree.levels[l].masks;
        std::uint64_t before = 0;
        for (std::size_t i = 0; i < m.size(); ++i) {
          if (i % kRankBlock == 0) store32(p + 4 * (i / kRankBlock), static_cast<std::uint32_t>(before));
          before += static_cast<std::uint64_t>(popcount8(m[i]));
        }
        break;
      }
      case SectionType::Colors:
        std::memcpy(p, tree.levels[l].colors.data(), tree.levels[l].colors.size());
        break;
      case SectionType::Normals: {
        const auto& nrm = tree.levels[l].normals;
        for (std::size_t i = 0; i < nrm.size(); ++i) store16(p + 2 * i, nrm[i]);
        break;
      }
      case SectionType::Shape:
        std::memcpy(p, tree.levels[l].slabs.data(), tree.levels[l].slabs.size());
        break;
      case SectionType::Fade: {
        // The tree's values, or the mask rule's where the level has none (what the bake of the
        // 1.0/1.1 writers computed).
        const LevelData& d = tree.levels[l];
        std::size_t k = 0;
        for (std::size_t i = 0; i < d.masks.size(); ++i) {
          for (unsigned slot = 0; slot < 8; ++slot) {
            if (d.masks[i] & (1u << slot)) continue;
            const unsigned f = d.fade.empty() ? maskFadeIndex(d.masks[i], slot) : d.fade[k];
            p[k / 2] = static_cast<std::uint8_t>(p[k / 2] | (f << (4 * (k & 1))));
            ++k;
          }
        }
        break;
      }
      case SectionType::Metadata:
        std::memcpy(p, tree.metadata.data(), tree.metadata.size());
        break;
    }
    entries[s].checksum = svo64(p, entries[s].size);
  }

  FileHeader h{};
  std::memcpy(h.magic, kMagic, 8);
  h.version_major = kVersionMajor;
  h.version_minor = !storedFade ? kVersionMinor : shaped ? kVersionMinorShape : kVersionMinorNoShape;
  h.header_size = sizeof(FileHeader);
  h.file_size = fileSize;
  h.flags = tree.flags;
  h.resolution = tree.resolution;
  h.level_count = levels;
  for (int a = 0; a < 3; ++a) {
    h.bounds_min[a] = tree.bounds_min[a];
    h.bounds_max[a] = tree.bounds_max[a];
    h.grid_origin[a] = tree.grid_origin[a];
  }
  h.voxel_size = tree.voxel_size;
  h.leaf_count = tree.levels.back().nodeCount();
  h.node_count = nodeTotal;
  encodeHead(h, entries, base);
  return {};
}

namespace {

// Removes temporary files "<dir>/.<name>.tmp.<pid>.XXXXXX" that a writer of the same output left
// behind when it was killed (SIGKILL, power loss: nothing can unlink them then), i.e. those whose
// <pid> is not a running process on this machine. Temporaries of a live writer, including a
// concurrent one writing the same output, are kept. Best effort: errors are ignored.
void removeStaleTemporaries(const std::string& dir, const std::string& name) {
  const std::string prefix = "." + name + ".tmp.";
  DIR* d = opendir(dir.c_str());
  if (!d) return;
  while (const dirent* e = readdir(d)) {
    const std::string entry = e->d_name;
    if (entry.compare(0, prefix.size(), prefix) != 0) continue;
    const std::size_t dot = entry.find('.', prefix.size());
    if (dot == std::string::npos || dot == prefix.size() || dot - prefix.size() > 9) continue;
    const std::string digits = entry.substr(prefix.size(), dot - prefix.size());
    if (digits.find_first_not_of("0123456789") != std::string::npos) continue;
    const pid_t pid = static_cast<pid_t>(std::stol(digits));
    if (pid <= 0 || pid == getpid()) continue;
    if (kill(pid, 0) != 0 && errno == ESRCH) unlink((dir + "/" + entry).c_str());
  }
  closedir(d);
}

}  // namespace

namespace {
struct Target {
  std::string dir, name;
};
// The directory and file name of an output path, or an IoError for a path naming a directory.
Error splitTarget(const std::string& path, Target* t) {
  const std::size_t slash = path.find_last_of('/');
  t->dir = slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash));
  t->name = slash == std::string::npos ? path : path.substr(slash + 1);
  if (t->name.empty()) return Error{Status::IoError, path + ": output path names a directory"};
  struct stat st {};
  if (stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode))
    return Error{Status::IoError, path + ": output path is a directory"};
  return {};
}

// Creates the temporary "<dir>/.<name>.tmp.<pid>.XXXXXX" of an output; returns its descriptor.
Error createTemporary(const std::string& path, const Target& t, std::string* tmp, int* fd) {
  *tmp = t.dir + "/." + t.name + ".tmp." + std::to_string(getpid()) + ".XXXXXX";
  std::vector<char> buf(tmp->begin(), tmp->end());
  buf.push_back('\0');
  *fd = mkstemp(buf.data());
  if (*fd < 0) {
    const int err = errno;
    return Error{Status::IoError, path + ": cannot create a file in '" + t.dir + "': " + std::strerror(err)};
  }
  tmp->assign(buf.data());
  return {};
}

// Writes `data` to a new temporary beside `path`, fsynced and closed; *tmp names it. On failure
// the temporary is removed.
Error stageFile(const std::string& path, const void* data, std::size_t size, std::string* tmp) {
  Target t;
  if (Error e = splitTarget(path, &t)) return e;
  removeStaleTemporaries(t.dir, t.name);
  int fd = -1;
  if (Error e = createTemporary(path, t, tmp, &fd)) return e;
  const mode_t mask = umask(0);
  umask(mask);
  auto failWith = [&](const char* what) {
    const int err = errno;
    close(fd);
    unlink(tmp->c_str());
    return Error{Status::IoError, path + ": " + what + ": " + std::strerror(err)};
  };
  if (fchmod(fd, static_cast<mode_t>(0666 & ~mask)) != 0) return failWith("cannot set permissions");
  const auto* p = static_cast<const std::uint8_t*>(data);
  std::size_t done = 0;
  while (done < size) {
    const ssize_t w = write(fd, p + done, size - done);
    if (w < 0) {
      if (errno == EINTR) continue;
      return failWith("write failed");
    }
    done += static_cast<std::size_t>(w);
  }
  if (fsync(fd) != 0) return failWith("fsync failed");
  if (close(fd) != 0) {
    const int err = errno;
    unlink(tmp->c_str());
    return Error{Status::IoError, path + ": close failed: " + std::strerror(err)};
  }
  return {};
}

void syncDirectory(const std::string& path) {
  Target t;
  if (splitTarget(path, &t)) return;
  const int dfd = open(t.dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (dfd >= 0) {
    fsync(dfd);  // best effort: make the rename durable
    close(dfd);
  }
}
}  // namespace

Error checkCanCreate(const std::string& path) {
  Target t;
  if (Error e = splitTarget(path, &t)) return e;
  std::string tmp;
  int fd = -1;
  if (Error e = createTemporary(path, t, &tmp, &fd)) return e;
  close(fd);
  unlink(tmp.c_str());
  return {};
}

StagedFiles::~StagedFiles() { discard(); }

void StagedFiles::discard() {
  for (const auto& f : files_) unlink(f.first.c_str());
  files_.clear();
}

Error StagedFiles::add(const std::string& path, const void* data, std::size_t size, bool rename_first) {
  std::string tmp;
  if (Error e = stageFile(path, data, size, &tmp)) {
    discard();
    return e;
  }
  files_.emplace(rename_first ? files_.begin() : files_.end(), tmp, path);
  return {};
}

Error StagedFiles::commit() {
  // A destination that became a directory since it was staged fails before any rename.
  for (const auto& f : files_) {
    Target t;
    if (Error e = splitTarget(f.second, &t)) {
      discard();
      return e;
    }
  }
  for (std::size_t k = 0; k < files_.size(); ++k) {
    if (rename(files_[k].first.c_str(), files_[k].second.c_str()) != 0) {
      const int err = errno;
      const std::string path = files_[k].second;
      files_.erase(files_.begin(), files_.begin() + static_cast<std::ptrdiff_t>(k));
      discard();
      return Error{Status::IoError, path + ": cannot rename into place: " + std::strerror(err)};
    }
  }
  for (const auto& f : files_) syncDirectory(f.second);
  files_.clear();
  return {};
}

Error writeFileAtomic(const std::string& path, const void* data, std::size_t size) {
  StagedFiles staged;
  if (Error e = staged.add(path, data, size)) return e;
  return staged.commit();
}

// ---- StreamWriter ----------------------------------------------------------------------------

struct StreamWriter::Stream {
  explicit Stream(std::uint64_t size) : hash(size) {}
  std::uint64_t written = 0;  // content bytes appended (buffered or on disk)
  std::uint64_t flushed = 0;  // of which on disk
  Svo64Stream hash;
  std::vector<std::uint8_t> buf;
};

namespace {
// Small appends are gathered per section up to this size (a level of a small brick is a few
// bytes); larger ones go straight to the file.
constexpr std::size_t kStreamBuffer = 16 * 1024;

bool pwriteAll(int fd, const std::uint8_t* p, std::size_t n, std::uint64_t offset) {
  while (n > 0) {
    const ssize_t w = pwrite(fd, p, n, static_cast<off_t>(offset));
    if (w < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    p += w;
    n -= static_cast<std::size_t>(w);
    offset += static_cast<std::uint64_t>(w);
  }
  return true;
}
}  // namespace

StreamWriter::StreamWriter() = default;
StreamWriter::~StreamWriter() { abandon(); }

void StreamWriter::abandon() {
  if (fd_ >= 0) close(fd_);
  fd_ = -1;
  if (!tmp_.empty()) unlink(tmp_.c_str());
  tmp_.clear();
}

Error StreamWriter::open(const std::string& path, const StreamLayout& layout) {
  abandon();
  path_ = path;
  layout_ = layout;
  const std::vector<std::uint64_t>& nodes = layout.nodes;
  if (nodes.empty() || nodes.size() > kMaxLevels || nodes[0] != 1) {
    return Error{Status::InvalidArgument, path + ": a stream layout needs 1.." + std::to_string(kMaxLevels) +
                                              " levels and one root"};
  }
  for (std::size_t l = 0; l < nodes.size(); ++l) {
    if (nodes[l] == 0 || (l > 0 && nodes[l] > 8 * nodes[l - 1])) {
      return Error{Status::InvalidArgument, path + ": level " + std::to_string(l) + " has " + std::to_string(nodes[l]) +
                                                " nodes, not in [1, 8 x the level above]"};
    }
  }
  const std::string limit = nodeLimitError(nodes);
  if (!limit.empty()) return Error{Status::InvalidArgument, path + ": " + limit};
  file_size_ = layoutSections(nodes, layout.shaped, false, layout.metadata.size(), &entries_);
  streams_.clear();
  streams_.reserve(entries_.size());
  for (const SectionEntry& e : entries_) streams_.emplace_back(e.size);
  Target t;
  if (Error e = splitTarget(path, &t)) return e;
  removeStaleTemporaries(t.dir, t.name);
  if (Error e = createTemporary(path, t, &tmp_, &fd_)) return e;
  const mode_t mask = umask(0);
  umask(mask);
  auto failWith = [&](const char* what) {
    const int err = errno;
    abandon();
    return Error{Status::IoError, path + ": " + what + ": " + std::strerror(err)};
  };
  if (fchmod(fd_, static_cast<mode_t>(0666 & ~mask)) != 0) return failWith("cannot set permissions");
  // The whole size at once: every byte not written later (padding, the table until finish) is 0.
  if (ftruncate(fd_, static_cast<off_t>(file_size_)) != 0) return failWith("cannot size the file");
  std::vector<std::uint8_t> levels(32 * nodes.size(), 0), directions(directionsBytes(), 0);
  encodeLevels(nodes, levels.data());
  encodeDirections(directions.data());
  if (Error e = append(SectionType::Levels, kGlobalLevel, levels.data(), levels.size())) return e;
  if (Error e = append(SectionType::Directions, kGlobalLevel, directions.data(), directions.size())) return e;
  return append(SectionType::Metadata, kGlobalLevel, layout.metadata.data(), layout.metadata.size());
}

Error StreamWriter::flush(Stream& s) {
  const std::size_t k = static_cast<std::size_t>(&s - streams_.data());
  if (!s.buf.empty() && !pwriteAll(fd_, s.buf.data(), s.buf.size(), entries_[k].offset + s.flushed)) {
    const int err = errno;
    abandon();
    return Error{Status::IoError, path_ + ": write failed: " + std::strerror(err)};
  }
  s.flushed += s.buf.size();
  s.buf.clear();
  return {};
}

Error StreamWriter::append(SectionType type, std::uint32_t level, const void* data, std::size_t size) {
  if (fd_ < 0) return Error{Status::InvalidArgument, path_ + ": the stream writer is not open"};
  std::size_t k = 0;
  while (k < entries_.size() && !(entries_[k].type == static_cast<std::uint32_t>(type) && entries_[k].level == level)) ++k;
  if (k == entries_.size()) {
    return Error{Status::InvalidArgument, path_ + ": no section of type " + std::to_string(static_cast<unsigned>(type)) +
                                              " at level " + std::to_string(level) + " in this layout"};
  }
  Stream& s = streams_[k];
  if (size > entries_[k].size - s.written) {
    return Error{Status::InvalidArgument, path_ + ": more content than section " + std::to_string(k) + " holds"};
  }
  if (size == 0) return {};
  const auto* p = static_cast<const std::uint8_t*>(data);
  s.hash.update(p, size);
  s.written += size;
  if (s.buf.size() + size <= kStreamBuffer) {
    s.buf.insert(s.buf.end(), p, p + size);
    return {};
  }
  if (Error e = flush(s)) return e;
  if (!pwriteAll(fd_, p, size, entries_[k].offset + s.flushed)) {
    const int err = errno;
    abandon();
    return Error{Status::IoError, path_ + ": write failed: " + std::strerror(err)};
  }
  s.flushed += size;
  return {};
}

Error StreamWriter::finish(StagedFiles* staged, bool rename_first) {
  auto failed = [&](Error e) {
    abandon();
    staged->discard();
    return e;
  };
  if (fd_ < 0) return failed(Error{Status::InvalidArgument, path_ + ": the stream writer is not open"});
  std::uint64_t nodeTotal = 0;
  for (const std::uint64_t n : layout_.nodes) nodeTotal += n;
  for (std::size_t k = 0; k < entries_.size(); ++k) {
    if (streams_[k].written != entries_[k].size) {
      return failed(Error{Status::InvalidArgument, path_ + ": section " + std::to_string(k) + " (type " +
                                                       std::to_string(entries_[k].type) + ", level " +
                                                       std::to_string(static_cast<std::int32_t>(entries_[k].level)) +
                                                       ") got " + std::to_string(streams_[k].written) + " of its " +
                                                       std::to_string(entries_[k].size) + " bytes"});
    }
    if (Error e = flush(streams_[k])) return failed(e);
    entries_[k].checksum = streams_[k].hash.value();
  }
  FileHeader h{};
  std::memcpy(h.magic, kMagic, 8);
  h.version_major = kVersionMajor;
  h.version_minor = kVersionMinor;
  h.header_size = sizeof(FileHeader);
  h.file_size = file_size_;
  h.flags = layout_.flags;
  h.level_count = static_cast<std::uint32_t>(layout_.nodes.size());
  h.resolution = 1u << (h.level_count - 1);
  for (int a = 0; a < 3; ++a) {
    h.bounds_min[a] = layout_.bounds_min[a];
    h.bounds_max[a] = layout_.bounds_max[a];
    h.grid_origin[a] = layout_.grid_origin[a];
  }
  h.voxel_size = layout_.voxel_size;
  h.leaf_count = layout_.nodes.back();
  h.node_count = nodeTotal;
  std::vector<std::uint8_t> head(sizeof(FileHeader) + sizeof(SectionEntry) * entries_.size(), 0);
  encodeHead(h, entries_, head.data());
  if (!pwriteAll(fd_, head.data(), head.size(), 0)) {
    const int err = errno;
    return failed(Error{Status::IoError, path_ + ": write failed: " + std::strerror(err)});
  }
  if (fsync(fd_) != 0) {
    const int err = errno;
    return failed(Error{Status::IoError, path_ + ": fsync failed: " + std::strerror(err)});
  }
  const int fd = fd_;
  fd_ = -1;
  if (close(fd) != 0) {
    const int err = errno;
    return failed(Error{Status::IoError, path_ + ": close failed: " + std::strerror(err)});
  }
  staged->files_.emplace(rename_first ? staged->files_.begin() : staged->files_.end(), tmp_, path_);
  tmp_.clear();
  return {};
}

Error writeFile(const Tree& tree, const std::string& path, FadeLayout layout) {
  std::vector<std::uint8_t> bytes;
  if (Error e = serialize(tree, &bytes, layout)) {
    e.message = path + ": " + e.message;
    return e;
  }
  return writeFileAtomic(path, bytes.data(), bytes.size());
}

}  // namespace svo::format
