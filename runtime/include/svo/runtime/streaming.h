// svo/runtime/streaming.h
// Brief (API): coarse-first streaming of one .svo file (docs/RUNTIME.md, "Streaming"): open a
// file whose levels are not all in memory, draw the resident prefix of levels at once, and
// bring finer levels in as the LOD asks for them, under a resident-memory budget.
//
// What is read and checked when:
//  - open(): the header and section table (the quick validation of SvoObject::open, time
//    independent of the payload), the three global sections (Levels records, direction table,
//    metadata) with their full validation (checksums, zero padding, direction entries), then the
//    coarse levels 0 .. k that fit StreamingOptions::initial_bytes (level 0 always), each with
//    its full validation. The object is drawable when open() returns.
//  - every finer level when it arrives, before it is installed: the checksums of its sections,
//    the zero padding after each, its masks, ranks, stored fade indices (1.0/1.1 files; a 1.2
//    file has no fade section, so a level's range is that much shorter) and shape bytes, and that its
//    masks name exactly the next level's node count (from the checksummed Levels records). So
//    level l's child and fade indices are proven in bounds of level l+1 and of the direction
//    table before any renderer sees level l; a renderer draws level l as its finest (it never
//    follows those indices) until l+1 is installed too. Levels are installed in order: the
//    resident levels are always a prefix 0 .. object().finestLevel().
//  - A level that fails (short read, truncation, checksum, structure) is never installed; error()
//    names the file and the reason, the coarser levels stay drawable and no finer level is
//    requested again.
//
// Threads. By default a loader thread reads and validates the requested level; update(),
// called by the application on its render thread between frames (never while a render of
// object() runs), installs what the loader finished, evicts, and asks for the next level. With
// StreamingOptions::background false, update() reads and validates the next level itself
// (blocking the caller for the read), for tools that prefer no thread.
//
// The budget. residentBytes() = the head (header, table, global sections) + the byte ranges of
// the resident levels. A level is requested only when it fits (residentBytes() + its range <=
// budget); update() evicts the finest resident levels first while residentBytes() exceeds the
// budget (after setBudget lowered it), but never a level the lambda drawn this frame uses
// (floor(drawn) + 1 and below): the cap then stays at or above the drawn lambda, so eviction
// never pops. Levels above the wanted one are kept while they fit (a cache); the LOD moves back
// up into them within its slew limit.
//
// Rendering never shows a level before it is in memory: object().levelCount() is the resident
// prefix, renderers refuse a lambda above its finest level, and LodController caps its target at
// the finest resident level and passes it to its filter as the ceiling (LodFilterInput::ceiling),
// so when a level arrives lambda moves on within the slew limit instead of jumping.
#pragma once

#include "svo/format/format.h"
#include "svo/runtime/error.h"
#include "svo/runtime/object.h"

#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace svo::runtime {

// Where the bytes of a file come from: a file (openFileReader), or a test's reader that delays
// or fails reads. read() is called by one thread at a time (the loader, or open()/update()).
class RangeReader {
 public:
  virtual ~RangeReader() = default;
  virtual const std::string& name() const = 0;  // the file's name, for messages
  virtual std::uint64_t size() const = 0;       // bytes the file holds now
  // Reads exactly `size` bytes at `offset` into `out`; IoError (or Truncated for a short read)
  // with a message that need not name the file (the caller prefixes name()).
  virtual format::Error read(std::uint64_t offset, std::uint64_t size, std::uint8_t* out) = 0;
};

// A reader of the file at `path` by pread(2). IoError (naming the file) when it cannot be
// opened or is not a regular file.
Error openFileReader(const std::string& path, std::unique_ptr<RangeReader>* out);

struct StreamingOptions {
  // Resident bytes allowed (head + resident levels). open() fails (InvalidArgument) when the
  // head and level 0 do not fit.
  std::uint64_t budget_bytes = std::uint64_t{256} << 20;
  // open() reads levels 0, 1, ... while their ranges total at most this (level 0 always).
  std::uint64_t initial_bytes = std::uint64_t{1} << 20;
  bool background = true;  // a loader thread; false: update() reads the next level itself
};

// Counters for tools, tests and benchmarks.
struct StreamingStats {
  std::uint64_t resident_bytes = 0;
  std::uint64_t head_bytes = 0;        // header, section table, global sections
  std::uint64_t bytes_read = 0;        // by open() and every level read since
  std::uint32_t resident_levels = 0;   // object().levelCount()
  std::uint32_t loads = 0;             // levels installed after open()
  std::uint32_t evictions = 0;
  double open_ms = 0.0;                // wall time of open()
};

class StreamedObject {
 public:
  StreamedObject(const StreamedObject&) = delete;
  StreamedObject& operator=(const StreamedObject&) = delete;
  ~StreamedObject();  // stops the loader (an in-flight read finishes first)

  // Opens through `reader` (owned from then on): reads and checks what the header comment says.
  // Errors name the file (reader->name()): IoError when it cannot be read, InvalidFile when it
  // is not a valid .svo, InvalidArgument for a bad reader or budget (error.h). *out is left
  // empty on failure. A file shorter than its header declares opens when the head and the
  // coarse levels are present (its metadata, the last section, is then empty): the levels it
  // cuts fail when requested.
  static Error open(std::unique_ptr<RangeReader> reader, const StreamingOptions& options,
                    std::unique_ptr<StreamedObject>* out);
  static Error openFile(const std::string& path, const StreamingOptions& options,
                        std::unique_ptr<StreamedObject>* out);

  // The object to draw and to give LodController; its address is stable for this object's life.
  const SvoObject& object() const { return object_; }

  // Once per frame, on the render thread, between renders: `wanted` = the LOD's target before
  // the resident cap (LodStats::wanted), `drawn` = the lambda drawn this frame. Installs a
  // finished level, evicts over the budget (see the header comment), and requests level
  // levelCount() when ceil(wanted) is finer than the resident levels, it fits, no read is in
  // flight and no level has failed. Returns true when the resident levels changed.
  bool update(double wanted, double drawn);

  // A new budget from the next update() on (eviction happens there).
  void setBudget(std::uint64_t bytes) { options_.budget_bytes = bytes; }
  std::uint64_t budget() const { return options_.budget_bytes; }
  std::uint64_t residentBytes() const;
  // Bytes of level l's range in the file (what making it resident costs).
  std::uint64_t levelBytes(std::uint32_t l) const;
  // The first level that failed ("<file>: level L: <reason>", InvalidFile or IoError); ok when
  // none has.
  Error error() const { return fromFormat(error_); }
  // True while a level read is requested and not yet installed.
  bool loading() const;
  // Blocks until the loader has finished its current request (tests, benchmarks).
  void waitLoader();
  StreamingStats stats() const;

 private:
  struct Loaded {
    std::uint32_t level = 0;
    std::vector<std::uint8_t> bytes;
    format::LevelView view;
    format::Error error;
  };
  StreamedObject() = default;
  static format::Error openImpl(std::unique_ptr<RangeReader> reader, const StreamingOptions& options,
                                std::unique_ptr<StreamedObject>* out);
  Loaded load(std::uint32_t level);  // read + checkLevel; any thread
  void install(Loaded&& loaded);     // render thread
  void loaderMain();

  SvoObject object_;
  format::View* view_ = nullptr;  // object_'s view, the one setLevel/clearLevel write
  std::unique_ptr<RangeReader> reader_;
  StreamingOptions options_;
  std::vector<std::vector<std::uint8_t>> head_;  // header + table, global sections, gaps
  std::uint64_t head_bytes_ = 0;
  std::vector<std::vector<std::uint8_t>> levels_;  // [level] -> its range's bytes (empty: not resident)
  std::uint32_t failed_level_ = 0xFFFFFFFFu;
  format::Error error_;
  StreamingStats stats_;

  // Loader thread state (mutex_ guards requested_, done_, has_done_, stop_).
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::thread thread_;
  int requested_ = -1;  // level asked for, until its result is in done_
  bool busy_ = false;   // the loader is reading requested_
  bool has_done_ = false;  // done_ holds a result update() has not taken yet
  Loaded done_;
  bool stop_ = false;
};

}  // namespace svo::runtime
