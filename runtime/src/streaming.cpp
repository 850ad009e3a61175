// Coarse-first streaming (streaming.h): a pread file reader, the head read and checked at open,
// and levels read, checked and installed in order under the resident budget.
#include "svo/runtime/streaming.h"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <utility>

namespace svo::runtime {

namespace {

class FileReader final : public RangeReader {
 public:
  FileReader(std::string path, int fd, std::uint64_t size) : path_(std::move(path)), fd_(fd), size_(size) {}
  ~FileReader() override { ::close(fd_); }
  FileReader(const FileReader&) = delete;
  FileReader& operator=(const FileReader&) = delete;
  const std::string& name() const override { return path_; }
  std::uint64_t size() const override { return size_; }
  format::Error read(std::uint64_t offset, std::uint64_t size, std::uint8_t* out) override {
    std::uint64_t done = 0;
    while (done < size) {
      const ssize_t n = ::pread(fd_, out + done, static_cast<std::size_t>(std::min<std::uint64_t>(size - done, 1u << 30)),
                                static_cast<off_t>(offset + done));
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) {
        const int err = errno;
        return format::Error{format::Status::IoError, "cannot read " + std::to_string(size) + " bytes at offset " +
                                                          std::to_string(offset) + ": " + std::strerror(err)};
      }
      if (n == 0)
        return format::Error{format::Status::Truncated, "file is truncated: " + std::to_string(offset + done) +
                                                            " bytes present, " + std::to_string(offset + size) + " needed"};
      done += static_cast<std::uint64_t>(n);
    }
    return {};
  }

 private:
  std::string path_;
  int fd_;
  std::uint64_t size_;
};

format::Error fail(format::Status s, const std::string& name, const std::string& m) {
  return format::Error{s, name + ": " + m};
}

std::uint64_t le64(const std::uint8_t* p) {
  std::uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}
std::uint32_t le32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}

// parseHead's reads: each range from the reader into a buffer the head keeps.
struct HeadFetch final : format::View::GlobalFetch {
  RangeReader* reader = nullptr;
  std::vector<std::vector<std::uint8_t>>* keep = nullptr;
  std::uint64_t bytes = 0;
  format::Error read(std::uint64_t offset, std::uint64_t size, const std::uint8_t** out) override {
    if (offset > reader->size() || size > reader->size() - offset)
      return format::Error{format::Status::Truncated, "file is truncated: a global section's bytes [" +
                                                          std::to_string(offset) + ", " + std::to_string(offset + size) +
                                                          ") are not all in the " + std::to_string(reader->size()) +
                                                          " bytes present"};
    std::vector<std::uint8_t> buf(static_cast<std::size_t>(size));
    if (format::Error e = reader->read(offset, size, buf.data())) return e;
    bytes += size;
    keep->push_back(std::move(buf));
    *out = keep->back().data();  // the vector's heap block does not move when `keep` grows
    return {};
  }
};

}  // namespace

Error openFileReader(const std::string& path, std::unique_ptr<RangeReader>* out) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    return Error::make(ErrorCode::IoError, path + ": cannot open: " + std::strerror(err));
  }
  struct stat st {};
  if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    return Error::make(ErrorCode::IoError, path + ": not a regular file");
  }
  *out = std::make_unique<FileReader>(path, fd, static_cast<std::uint64_t>(st.st_size));
  return {};
}

Error StreamedObject::openFile(const std::string& path, const StreamingOptions& options,
                               std::unique_ptr<StreamedObject>* out) {
  out->reset();
  std::unique_ptr<RangeReader> reader;
  if (Error e = openFileReader(path, &reader)) return e;
  return open(std::move(reader), options, out);
}

Error StreamedObject::open(std::unique_ptr<RangeReader> reader, const StreamingOptions& options,
                           std::unique_ptr<StreamedObject>* out) {
  return fromFormat(openImpl(std::move(reader), options, out));
}

format::Error StreamedObject::openImpl(std::unique_ptr<RangeReader> reader, const StreamingOptions& options,
                                       std::unique_ptr<StreamedObject>* out) {
  const auto start = std::chrono::steady_clock::now();
  out->reset();
  if (!reader) return format::Error{format::Status::InvalidArgument, "no reader"};
  const std::string name = reader->name();
  const std::uint64_t present = reader->size();
  constexpr std::uint64_t kHeader = sizeof(format::FileHeader);
  if (present < kHeader)
    return fail(format::Status::Truncated, name,
                "file of " + std::to_string(present) + " bytes is shorter than the 128-byte header");
  std::unique_ptr<StreamedObject> s(new StreamedObject());
  s->reader_ = std::move(reader);
  s->options_ = options;

  // The header, then header + section table in one buffer (parseHead checks both).
  std::vector<std::uint8_t> head(kHeader);
  if (format::Error e = s->reader_->read(0, kHeader, head.data())) return fail(e.status, name, e.message);
  const std::uint64_t declared = le64(head.data() + 16);
  if (std::memcmp(head.data(), format::kMagic, 8) == 0 && declared < present)
    return fail(format::Status::SizeMismatch, name,
                std::to_string(present - declared) + " trailing bytes after the " + std::to_string(declared) +
                    " bytes the header declares");
  const std::uint32_t sections = le32(head.data() + 36);
  if (std::memcmp(head.data(), format::kMagic, 8) == 0 && sections > 0 && sections <= format::kMaxSections) {
    const std::uint64_t tableEnd = kHeader + std::uint64_t{sizeof(format::SectionEntry)} * sections;
    if (tableEnd > present)
      return fail(format::Status::Truncated, name, "section table runs past the end of the file");
    head.resize(static_cast<std::size_t>(tableEnd));
    if (format::Error e = s->reader_->read(kHeader, tableEnd - kHeader, head.data() + kHeader))
      return fail(e.status, name, e.message);
  }
  s->stats_.bytes_read = head.size();
  HeadFetch fetch;
  fetch.reader = s->reader_.get();
  fetch.keep = &s->head_;
  s->head_.reserve(8);
  auto view = std::make_unique<format::View>();
  if (format::Error e = format::View::parseHead(head.data(), head.size(), fetch, view.get()))
    return fail(e.status, name, e.message);
  s->head_bytes_ = head.size() + fetch.bytes;
  s->stats_.bytes_read += fetch.bytes;
  s->head_.push_back(std::move(head));
  s->levels_.resize(view->levelCount());

  s->object_.view_ = view.get();
  s->view_ = view.get();
  s->object_.owned_view_ = std::move(view);
  s->object_.name_ = name;
  s->object_.streamed_ = true;
  s->object_.resident_levels_ = 0;

  // The coarse levels.
  std::uint64_t initial = 0;
  for (std::uint32_t l = 0; l < s->view_->levelCount(); ++l) {
    const std::uint64_t bytes = s->levelBytes(l);
    if (l > 0 && initial + bytes > options.initial_bytes) break;
    if (s->residentBytes() + bytes > options.budget_bytes) {
      if (l > 0) break;
      return fail(format::Status::InvalidArgument, name,
                  "resident budget of " + std::to_string(options.budget_bytes) + " bytes is smaller than the head and level 0 (" +
                      std::to_string(s->residentBytes() + bytes) + " bytes)");
    }
    Loaded loaded = s->load(l);
    if (loaded.error) {
      if (l == 0) return loaded.error;
      s->install(std::move(loaded));  // recorded as the failed level; the coarser ones stay
      break;
    }
    initial += bytes;
    s->install(std::move(loaded));
  }
  s->stats_.loads = 0;  // counts levels installed after open
  // A cut that spares every level took only the metadata (parseHead left it empty): say so now,
  // as no level read will.
  std::uint64_t lastOffset = 0, lastSize = 0;
  s->view_->levelRange(s->view_->levelCount() - 1, &lastOffset, &lastSize);
  if (present < declared && present >= lastOffset + lastSize && !s->error_)
    s->error_ = fail(format::Status::Truncated, name,
                     "file is truncated: " + std::to_string(present) + " of " + std::to_string(declared) +
                         " declared bytes present; the levels are complete, the metadata section is lost");
  if (options.background) s->thread_ = std::thread([p = s.get()] { p->loaderMain(); });
  s->stats_.open_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  *out = std::move(s);
  return {};
}

StreamedObject::~StreamedObject() {
  if (thread_.joinable()) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }
}

std::uint64_t StreamedObject::levelBytes(std::uint32_t l) const {
  if (!view_ || l >= view_->levelCount()) return 0;
  std::uint64_t offset = 0, size = 0;
  view_->levelRange(l, &offset, &size);
  return size;
}

std::uint64_t StreamedObject::residentBytes() const {
  std::uint64_t bytes = head_bytes_;
  for (std::uint32_t l = 0; l < object_.resident_levels_; ++l) bytes += levels_[l].size();
  return bytes;
}

StreamedObject::Loaded StreamedObject::load(std::uint32_t level) {
  Loaded r;
  r.level = level;
  const std::string& name = reader_->name();
  const std::string at = "level " + std::to_string(level) + ": ";
  std::uint64_t offset = 0, size = 0;
  view_->levelRange(level, &offset, &size);
  const std::uint64_t present = reader_->size();
  if (offset > present || size > present - offset) {
    r.error = fail(format::Status::Truncated, name,
                   at + "file is truncated: the level's bytes [" + std::to_string(offset) + ", " + std::to_string(offset + size) +
                       ") end past the " + std::to_string(present) + " bytes present (the header declares " +
                       std::to_string(view_->header().file_size) + ")");
    return r;
  }
  r.bytes.resize(static_cast<std::size_t>(size));
  if (format::Error e = reader_->read(offset, size, r.bytes.data())) {
    r.error = fail(e.status, name, at + e.message);
    return r;
  }
  if (format::Error e = view_->checkLevel(level, r.bytes.data(), size, &r.view)) {
    // checkLevel's structure messages start with "level L: " already.
    const std::string prefix = e.message.compare(0, at.size(), at) == 0 ? "" : at;
    r.error = fail(e.status, name, prefix + e.message);
  }
  return r;
}

void StreamedObject::install(Loaded&& loaded) {
  stats_.bytes_read += loaded.bytes.size();
  if (loaded.error) {
    if (!error_) error_ = loaded.error;
    failed_level_ = std::min(failed_level_, loaded.level);
    return;
  }
  // A level the prefix no longer reaches (evicted below it meanwhile), or one the lowered
  // budget no longer admits, is dropped.
  if (loaded.level != object_.resident_levels_ || residentBytes() + loaded.bytes.size() > options_.budget_bytes) return;
  levels_[loaded.level] = std::move(loaded.bytes);  // the heap block, which loaded.view points into, moves along
  view_->setLevel(loaded.level, loaded.view);
  ++object_.resident_levels_;
  ++stats_.loads;
}

void StreamedObject::loaderMain() {
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    cv_.wait(lock, [&] { return stop_ || (requested_ >= 0 && !has_done_ && !busy_); });
    if (stop_) return;
    const auto level = static_cast<std::uint32_t>(requested_);
    busy_ = true;
    lock.unlock();
    Loaded r = load(level);
    lock.lock();
    done_ = std::move(r);
    has_done_ = true;
    busy_ = false;
    requested_ = -1;
    cv_.notify_all();
  }
}

bool StreamedObject::loading() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return requested_ >= 0 || has_done_;
}

void StreamedObject::waitLoader() {
  if (!thread_.joinable()) return;
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait(lock, [&] { return requested_ < 0; });
}

StreamingStats StreamedObject::stats() const {
  StreamingStats s = stats_;
  s.resident_bytes = residentBytes();
  s.head_bytes = head_bytes_;
  s.resident_levels = object_.resident_levels_;
  return s;
}

bool StreamedObject::update(double wanted, double drawn) {
  const std::uint32_t before = object_.resident_levels_;
  bool inFlight = false;
  if (thread_.joinable()) {
    Loaded done;
    bool has = false;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (has_done_) {
        done = std::move(done_);
        has_done_ = false;
        has = true;
      }
      inFlight = requested_ >= 0;
    }
    if (has) install(std::move(done));
  }

  // Evict finest-first over the budget, never a level the drawn lambda uses.
  const double d = std::isfinite(drawn) && drawn > 0.0 ? drawn : 0.0;
  const auto drawnTop = static_cast<std::uint32_t>(std::min(std::floor(d) + 1.0, 64.0));
  while (residentBytes() > options_.budget_bytes && object_.resident_levels_ > drawnTop + 1) {
    const std::uint32_t l = object_.resident_levels_ - 1;
    --object_.resident_levels_;
    view_->clearLevel(l);
    std::vector<std::uint8_t>().swap(levels_[l]);
    ++stats_.evictions;
  }

  // Ask for the next level.
  const std::uint32_t fileLevels = view_->levelCount();
  const double w = std::isfinite(wanted) ? std::min(std::max(wanted, 0.0), static_cast<double>(fileLevels - 1)) : 0.0;
  const auto want = static_cast<std::uint32_t>(std::ceil(w - 1e-9));
  const std::uint32_t next = object_.resident_levels_;
  if (!inFlight && next <= want && next < fileLevels && next < failed_level_ &&
      residentBytes() + levelBytes(next) <= options_.budget_bytes) {
    if (thread_.joinable()) {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        requested_ = static_cast<int>(next);
      }
      cv_.notify_all();
    } else {
      install(load(next));
    }
  }
  return object_.resident_levels_ != before;
}

}  // namespace svo::runtime
