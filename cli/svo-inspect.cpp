// svo-inspect: summarise, validate, dump and export .svo files. A thin layer over svo::format
// (and libsvo's exporters when built with the bake library).
#include "cli_common.h"
#include "svo/format/format.h"
#include "svo/format/slab.h"
#ifdef SVO_HAVE_BAKE
#include "svo/bake/export.h"
#endif

#include <nlohmann/json.hpp>

#include <array>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

using namespace svo;
using json = nlohmann::ordered_json;

namespace {

const char* kUsage =
    "Usage: svo-inspect FILE [options]\n"
    "Summarise, validate, dump or export a .svo file.\n"
    "\n"
    "  (no option)            human summary: version, shape, resolution, bounds, levels table, sizes\n"
    "  --json                 the summary as one JSON object (schema: formats/svo-inspect.schema.json)\n"
    "  --validate             full validation (checksums, masks, ranks, stored fade indices); exit 0 if valid\n"
    "  --level L              the level for --dump and the exports (0 = root)\n"
    "  --dump                 write the level's nodes to stdout (or --output FILE)\n"
    "  --dump-format F        csv (default) or jsonl\n"
    "  --output FILE          where --dump writes (default: stdout)\n"
    "  --export-ply OUT.ply   write the level as a coloured point cloud (binary PLY)\n"
    "  --export-vdb OUT.vdb   write the level as OpenVDB grids 'color' and 'normal'\n"
    "  -h, --help             this help\n"
    "\n"
    "Exit codes: 0 ok, 1 invalid arguments, 2 I/O error, 3 invalid file, 5 unsupported in this build.\n";

std::string fmtFloat(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

std::string versionString(const format::FileHeader& h) {
  return std::to_string(h.version_major) + "." + std::to_string(h.version_minor);
}

bool hasShapes(const format::View& v) { return v.level(0).slabs != nullptr; }
// Fade sections (1.0/1.1 files) on the levels above the leaves; a 1.2 file has none (the mask rule).
bool storesFade(const format::View& v) { return v.header().version_minor < format::kVersionMinorFadeFromMasks; }

// Nodes of a level per slab half-thickness code hq (0..7, 7 = whole cube; svo/format/slab.h).
std::array<std::uint64_t, 8> halfCodes(const format::LevelView& lv) {
  std::array<std::uint64_t, 8> h{};
  for (std::uint64_t i = 0; lv.slabs && i < lv.node_count; ++i) ++h[lv.slabs[i] & 7u];
  return h;
}

json summaryJson(const format::View& v) {
  const format::FileHeader& h = v.header();
  json j;
  j["format_version"] = versionString(h);
  const format::ByteBreakdown b = format::byteBreakdown(v);
  j["shape"] = {{"present", hasShapes(v)}, {"kind", hasShapes(v) ? "slab" : "cube"}, {"bytes", b.shape}};
  j["fade"] = {{"stored", storesFade(v)}, {"bytes", b.directions}};
  j["resolution"] = h.resolution;
  j["flags"] = json::array();
  if (h.flags & format::kFlagSolid) j["flags"].push_back("solid");
  j["bounds"] = {{"min", {h.bounds_min[0], h.bounds_min[1], h.bounds_min[2]}},
                 {"max", {h.bounds_max[0], h.bounds_max[1], h.bounds_max[2]}}};
  j["grid_origin"] = {h.grid_origin[0], h.grid_origin[1], h.grid_origin[2]};
  j["voxel_size"] = h.voxel_size;
  j["levels"] = json::array();
  for (std::uint32_t l = 0; l < v.levelCount(); ++l) {
    json lv = {{"level", l},
               {"nodes", v.level(l).node_count},
               {"redundant_nodes", v.level(l).redundant_count},
               {"bytes", format::levelBytes(v, l)}};
    if (hasShapes(v)) lv["shape_half_codes"] = halfCodes(v.level(l));
    j["levels"].push_back(lv);
  }
  j["leaf_voxels"] = h.leaf_count;
  j["nodes"] = h.node_count;
  j["file_bytes"] = h.file_size;
  j["bytes_per_leaf_voxel"] = static_cast<double>(h.file_size) / static_cast<double>(h.leaf_count);
  j["breakdown"] = {{"header", b.header},         {"structure", b.structure}, {"attributes", b.attributes},
                    {"directions", b.directions}, {"shape", b.shape},         {"metadata", b.metadata},
                    {"padding", b.padding}};
  const std::string_view meta = v.metadata();
  json m = json::parse(meta.begin(), meta.end(), nullptr, false);
  j["metadata"] = m.is_discarded() ? json(std::string(meta)) : m;
  return j;
}

void printSummary(const std::string& path, const format::View& v) {
  const format::FileHeader& h = v.header();
  std::printf("file: %s\n", path.c_str());
  std::printf("format version: %s\n", versionString(h).c_str());
  std::printf("shape: %s\n", hasShapes(v) ? "slab per node (format 1.1 shape sections)" : "whole cubes (no shape sections)");
  std::printf("fade directions: %s\n", storesFade(v) ? "stored, 4 bits per redundant slot (format 1.0/1.1 fade sections)"
                                                      : "from the child masks (format 1.2, no fade sections)");
  std::printf("resolution: %u (%u levels)\n", h.resolution, h.level_count);
  std::printf("mode: %s\n", (h.flags & format::kFlagSolid) ? "solid" : "surface");
  std::printf("bounds: min (%s, %s, %s) max (%s, %s, %s)\n", fmtFloat(h.bounds_min[0]).c_str(),
              fmtFloat(h.bounds_min[1]).c_str(), fmtFloat(h.bounds_min[2]).c_str(), fmtFloat(h.bounds_max[0]).c_str(),
              fmtFloat(h.bounds_max[1]).c_str(), fmtFloat(h.bounds_max[2]).c_str());
  std::printf("grid: origin (%s, %s, %s), voxel size %s\n", fmtFloat(h.grid_origin[0]).c_str(),
              fmtFloat(h.grid_origin[1]).c_str(), fmtFloat(h.grid_origin[2]).c_str(), fmtFloat(h.voxel_size).c_str());
  std::printf("%5s %12s %12s %12s\n", "level", "nodes", "redundant", "bytes");
  for (std::uint32_t l = 0; l < v.levelCount(); ++l)
    std::printf("%5u %12llu %12llu %12llu\n", l, static_cast<unsigned long long>(v.level(l).node_count),
                static_cast<unsigned long long>(v.level(l).redundant_count),
                static_cast<unsigned long long>(format::levelBytes(v, l)));
  const format::ByteBreakdown b = format::byteBreakdown(v);
  std::printf("leaf voxels: %llu\n", static_cast<unsigned long long>(h.leaf_count));
  std::printf("file bytes: %llu\n", static_cast<unsigned long long>(h.file_size));
  std::printf("bytes per leaf voxel: %.3f\n", static_cast<double>(h.file_size) / static_cast<double>(h.leaf_count));
  std::printf("breakdown: structure %llu, attributes %llu, directions %llu, shape %llu, header %llu, metadata %llu, padding %llu\n",
              static_cast<unsigned long long>(b.structure), static_cast<unsigned long long>(b.attributes),
              static_cast<unsigned long long>(b.directions), static_cast<unsigned long long>(b.shape),
              static_cast<unsigned long long>(b.header), static_cast<unsigned long long>(b.metadata),
              static_cast<unsigned long long>(b.padding));
  if (hasShapes(v)) {
    std::printf("slab half thickness per level (nodes with h = 0, 1/64, 1/32, 1/16, 1/8, 1/4, 1/2 cell, whole cube):\n");
    for (std::uint32_t l = 0; l < v.levelCount(); ++l) {
      const auto hc = halfCodes(v.level(l));
      std::printf("%5u", l);
      for (auto c : hc) std::printf(" %10llu", static_cast<unsigned long long>(c));
      std::printf("\n");
    }
  }
}

std::string dumpLevel(const format::View& v, std::uint32_t level, bool jsonl) {
  const auto coords = format::levelCoordinates(v, level);
  const format::LevelView& lv = v.level(level);
  const bool leaf = level + 1 == v.levelCount();
  std::ostringstream out;
  if (!jsonl) out << "index,id,x,y,z,r,g,b,nx,ny,nz,child_mask,redundant\n";
  for (std::uint64_t i = 0; i < lv.node_count; ++i) {
    const auto n = format::decodeNormalOct16(lv.normal(i));
    const unsigned mask = lv.mask(i);
    const std::uint32_t id = v.nodeIds().id(level, i);
    if (jsonl) {
      json j;
      j["index"] = i;
      j["id"] = id;
      j["xyz"] = {coords[i][0], coords[i][1], coords[i][2]};
      j["color"] = {lv.colors[3 * i], lv.colors[3 * i + 1], lv.colors[3 * i + 2]};
      j["normal"] = {std::stod(fmtFloat(n[0])), std::stod(fmtFloat(n[1])), std::stod(fmtFloat(n[2]))};
      j["child_mask"] = mask;
      j["redundant"] = json::array();
      if (!leaf)
        for (unsigned s = 0; s < 8; ++s) {
          if (mask & (1u << s)) continue;
          const unsigned f = lv.fadeIndex(i, s);
          const float* d = v.direction(s, f);
          j["redundant"].push_back({{"slot", s}, {"fade", f}, {"direction", {d[0], d[1], d[2]}}});
        }
      out << j.dump() << "\n";
    } else {
      out << i << ',' << id << ',' << coords[i][0] << ',' << coords[i][1] << ',' << coords[i][2] << ','
          << unsigned(lv.colors[3 * i]) << ',' << unsigned(lv.colors[3 * i + 1]) << ',' << unsigned(lv.colors[3 * i + 2])
          << ',' << fmtFloat(n[0]) << ',' << fmtFloat(n[1]) << ',' << fmtFloat(n[2]) << ',' << mask << ',';
      // Redundant slots as "slot:fade" separated by ';'.
      bool first = true;
      if (!leaf)
        for (unsigned s = 0; s < 8; ++s) {
          if (mask & (1u << s)) continue;
          out << (first ? "" : ";") << s << ':' << unsigned(lv.fadeIndex(i, s));
          first = false;
        }
      out << "\n";
    }
  }
  return out.str();
}

}  // namespace

int main(int argc, char** argv) {
  cli::init("svo-inspect");
  std::string file, output, ply, vdb, dumpFormat = "csv";
  bool wantJson = false, validate = false, dump = false, haveLevel = false;
  long long level = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](std::string* out) {
      if (i + 1 >= argc) return false;
      *out = argv[++i];
      return true;
    };
    std::string tmp;
    if (a == "-h" || a == "--help") {
      std::fputs(kUsage, stdout);
      return cli::kExitOk;
    } else if (a == "--json") {
      wantJson = true;
    } else if (a == "--validate") {
      validate = true;
    } else if (a == "--dump") {
      dump = true;
    } else if (a == "--level") {
      if (!value(&tmp) || !cli::parseInt(tmp, 0, format::kMaxLevels - 1, &level))
        return cli::usageError("--level needs an integer between 0 and 16");
      haveLevel = true;
    } else if (a == "--dump-format") {
      if (!value(&dumpFormat) || (dumpFormat != "csv" && dumpFormat != "jsonl"))
        return cli::usageError("--dump-format must be csv or jsonl");
    } else if (a == "--output" || a == "-o") {
      if (!value(&output)) return cli::usageError(a + " needs a file name");
    } else if (a == "--export-ply") {
      if (!value(&ply)) return cli::usageError("--export-ply needs a file name");
    } else if (a == "--export-vdb") {
      if (!value(&vdb)) return cli::usageError("--export-vdb needs a file name");
    } else if (!a.empty() && a[0] == '-') {
      return cli::usageError("unknown option '" + a + "'");
    } else if (file.empty()) {
      file = a;
    } else {
      return cli::usageError("more than one input file given ('" + file + "' and '" + a + "')");
    }
  }
  if (file.empty()) return cli::usageError("no input file");
  const bool needsLevel = dump || !ply.empty() || !vdb.empty();
  if (needsLevel && !haveLevel) return cli::usageError("--dump, --export-ply and --export-vdb need --level L");
  if (haveLevel && !needsLevel) return cli::usageError("--level is only used with --dump, --export-ply or --export-vdb");
  if (!output.empty() && !dump) return cli::usageError("--output is only used with --dump");

  format::MappedFile f;
  if (format::Error e = format::MappedFile::open(file, &f)) {
    cli::error(e.message);
    return e.status == format::Status::IoError ? cli::kExitIoError : cli::kExitInvalidInput;
  }
  const format::View& v = f.view();
  // Dumps and exports walk child indices, so they need a fully valid file.
  if (validate || needsLevel) {
    if (format::Error e = v.validateFull()) {
      cli::error(file + ": " + e.message);
      return cli::kExitInvalidInput;
    }
  }
  if (haveLevel && static_cast<std::uint32_t>(level) >= v.levelCount())
    return cli::usageError("--level " + std::to_string(level) + " does not exist in " + file + " (levels 0.." +
                           std::to_string(v.levelCount() - 1) + ")");
  const auto lvl = static_cast<std::uint32_t>(level);

  if (dump) {
    const std::string text = dumpLevel(v, lvl, dumpFormat == "jsonl");
    if (output.empty()) {
      std::fwrite(text.data(), 1, text.size(), stdout);
    } else if (format::Error e = format::writeFileAtomic(output, text.data(), text.size())) {
      cli::error(e.message);
      return cli::kExitIoError;
    }
  }
  if (!ply.empty() || !vdb.empty()) {
#ifdef SVO_HAVE_BAKE
    if (!ply.empty())
      if (bake::Error e = bake::exportLevelPly(v, lvl, ply)) {
        cli::error(e.message);
        return cli::kExitIoError;
      }
    if (!vdb.empty())
      if (bake::Error e = bake::exportLevelVdb(v, lvl, vdb)) {
        cli::error(e.message);
        return cli::kExitIoError;
      }
#else
    cli::error("this svo-inspect was built without libsvo: --export-ply and --export-vdb are unavailable");
    return cli::kExitUnsupported;
#endif
  }
  if (validate && !wantJson && !dump) std::printf("%s: valid\n", file.c_str());
  if (wantJson) {
    json j = summaryJson(v);
    if (validate) j["valid"] = true;
    std::printf("%s\n", j.dump(2).c_str());
  } else if (!validate && !needsLevel) {
    printSummary(file, v);
  }
  return cli::kExitOk;
}
