#include "svo/bake/export.h"

#include <openvdb/openvdb.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

namespace svo::bake {
namespace {

float srgbToLinear(std::uint8_t v) {
  const float c = static_cast<float>(v) / 255.0f;
  return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f);
}

void put(std::vector<std::uint8_t>& out, const void* p, std::size_t n) {
  const auto* b = static_cast<const std::uint8_t*>(p);
  out.insert(out.end(), b, b + n);
}

Error checkLevel(const format::View& view, std::uint32_t level) {
  if (level >= view.levelCount())
    return Error::make(ErrorCode::InvalidArgument, "level " + std::to_string(level) + " does not exist (the file has levels 0.." +
                                                       std::to_string(view.levelCount() - 1) + ")");
  return Error::ok();
}

}  // namespace

Error exportLevelPly(const format::View& view, std::uint32_t level, const std::string& path) {
  if (Error e = checkLevel(view, level)) return e;
  const auto coords = format::levelCoordinates(view, level);
  const format::LevelView& lv = view.level(level);
  std::string head = "ply\nformat binary_little_endian 1.0\ncomment svo level " + std::to_string(level) +
                     "\nelement vertex " + std::to_string(coords.size()) +
                     "\nproperty float x\nproperty float y\nproperty float z\n"
                     "property float nx\nproperty float ny\nproperty float nz\n"
                     "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
  std::vector<std::uint8_t> out(head.begin(), head.end());
  out.reserve(out.size() + coords.size() * 27);
  for (std::size_t i = 0; i < coords.size(); ++i) {
    const auto c = format::cellCenter(view.header(), level, coords[i]);
    const auto n = format::decodeNormalOct16(lv.normal(i));
    put(out, c.data(), 12);  // the project only targets little-endian hosts
    put(out, n.data(), 12);
    put(out, lv.colors + 3 * i, 3);
  }
  if (format::Error e = format::writeFileAtomic(path, out.data(), out.size()))
    return Error::make(ErrorCode::IoError, e.message);
  return Error::ok();
}

Error exportLevelVdb(const format::View& view, std::uint32_t level, const std::string& path) {
  if (Error e = checkLevel(view, level)) return e;
  openvdb::initialize();
  const auto coords = format::levelCoordinates(view, level);
  const format::LevelView& lv = view.level(level);
  const double size = format::cellSize(view.header(), level);
  auto xform = openvdb::math::Transform::createLinearTransform(size);
  // Index (0,0,0)'s centre is at grid_origin + size/2.
  xform->postTranslate(openvdb::Vec3d(view.header().grid_origin[0] + 0.5 * size,
                                      view.header().grid_origin[1] + 0.5 * size,
                                      view.header().grid_origin[2] + 0.5 * size));
  auto color = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
  auto normal = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
  color->setName("color");
  normal->setName("normal");
  color->setTransform(xform);
  normal->setTransform(xform->copy());
  color->setGridClass(openvdb::GRID_UNKNOWN);
  normal->setVectorType(openvdb::VEC_COVARIANT_NORMALIZE);
  auto ca = color->getAccessor();
  auto na = normal->getAccessor();
  for (std::size_t i = 0; i < coords.size(); ++i) {
    const openvdb::Coord ijk(static_cast<int>(coords[i][0]), static_cast<int>(coords[i][1]), static_cast<int>(coords[i][2]));
    ca.setValue(ijk, openvdb::Vec3s(srgbToLinear(lv.colors[3 * i]), srgbToLinear(lv.colors[3 * i + 1]),
                                    srgbToLinear(lv.colors[3 * i + 2])));
    const auto n = format::decodeNormalOct16(lv.normal(i));
    na.setValue(ijk, openvdb::Vec3s(n[0], n[1], n[2]));
  }
  const std::size_t slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? "." : path.substr(0, slash);
  std::string tmp = dir + "/.svo-export.tmp.XXXXXX";
  std::vector<char> buf(tmp.begin(), tmp.end());
  buf.push_back('\0');
  const int fd = mkstemp(buf.data());
  if (fd < 0) return Error::make(ErrorCode::IoError, path + ": cannot create a file in '" + dir + "': " + std::strerror(errno));
  close(fd);
  tmp.assign(buf.data());
  try {
    openvdb::io::File file(tmp);
    openvdb::GridPtrVec grids{color, normal};
    file.write(grids);
    file.close();
  } catch (const std::exception& ex) {
    unlink(tmp.c_str());
    return Error::make(ErrorCode::IoError, path + ": OpenVDB write failed: " + ex.what());
  }
  const mode_t mask = umask(0);
  umask(mask);
  chmod(tmp.c_str(), static_cast<mode_t>(0666 & ~mask));
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    unlink(tmp.c_str());
    return Error::make(ErrorCode::IoError, path + ": cannot rename into place: " + std::strerror(err));
  }
  return Error::ok();
}

}  // namespace svo::bake
