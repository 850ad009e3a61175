// tests/bake/brick_triangles_test_util.h
// Brief: a small heightfield PLY with vertex colours, written like scripts/make-terrain's output
// (binary little-endian or ASCII), plus one quad (fanned by the import) and one degenerate face,
// for the brick triangle file tests (test_brick_triangles.cpp, test_brick_triangles_cli.cpp).
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

namespace svo::bake::testutil {

inline void writeColourPly(const std::string& path, int g, bool ascii, bool faceColours = false) {
  std::vector<float> xyz;
  std::vector<std::uint8_t> rgb;
  for (int j = 0; j < g; ++j) {
    for (int i = 0; i < g; ++i) {
      const float x = static_cast<float>(i) / static_cast<float>(g - 1) * 10.0f - 5.0f;
      const float y = static_cast<float>(j) / static_cast<float>(g - 1) * 10.0f - 5.0f;
      const float z = 1.5f * std::sin(0.9f * x) * std::cos(0.7f * y) + 0.2f * x;
      xyz.insert(xyz.end(), {x, y, z});
      rgb.insert(rgb.end(), {static_cast<std::uint8_t>(i * 255 / (g - 1)), static_cast<std::uint8_t>(j * 255 / (g - 1)),
                             static_cast<std::uint8_t>((i * j) % 256)});
    }
  }
  std::vector<std::vector<int>> faces;
  for (int j = 0; j + 1 < g; ++j) {
    for (int i = 0; i + 1 < g; ++i) {
      const int a = j * g + i, b = a + 1, c = a + g, d = c + 1;
      if (i == 0 && j == 0) {
        faces.push_back({a, b, d, c});  // a quad: two fan triangles
      } else {
        faces.push_back({a, b, d});
        faces.push_back({a, d, c});
      }
    }
  }
  faces.push_back({0, 0, 1});  // degenerate: dropped by the import
  std::string head = std::string("ply\nformat ") + (ascii ? "ascii" : "binary_little_endian") +
                     " 1.0\ncomment brick triangle test\nelement vertex " + std::to_string(g * g) +
                     "\nproperty float x\nproperty float y\nproperty float z\n";
  if (!faceColours) head += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  head += "element face " + std::to_string(faces.size()) + "\nproperty list uchar int vertex_indices\n";
  if (faceColours) head += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  head += "end_header\n";
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return;
  std::fwrite(head.data(), 1, head.size(), f);
  for (int v = 0; v < g * g; ++v) {
    if (ascii) {
      std::fprintf(f, "%.9g %.9g %.9g", xyz[3 * v], xyz[3 * v + 1], xyz[3 * v + 2]);
      if (!faceColours) std::fprintf(f, " %d %d %d", rgb[3 * v], rgb[3 * v + 1], rgb[3 * v + 2]);
      std::fprintf(f, "\n");
    } else {
      std::fwrite(&xyz[3 * v], 4, 3, f);
      if (!faceColours) std::fwrite(&rgb[3 * v], 1, 3, f);
    }
  }
  for (std::size_t k = 0; k < faces.size(); ++k) {
    const auto& face = faces[k];
    const std::uint8_t c[3] = {static_cast<std::uint8_t>(k * 37 % 256), static_cast<std::uint8_t>(k * 11 % 256), 200};
    if (ascii) {
      std::fprintf(f, "%zu", face.size());
      for (int i : face) std::fprintf(f, " %d", i);
      if (faceColours) std::fprintf(f, " %d %d %d", c[0], c[1], c[2]);
      std::fprintf(f, "\n");
    } else {
      const auto n = static_cast<std::uint8_t>(face.size());
      std::fwrite(&n, 1, 1, f);
      for (int i : face) std::fwrite(&i, 4, 1, f);
      if (faceColours) std::fwrite(c, 1, 3, f);
    }
  }
  std::fclose(f);
}

}  // namespace svo::bake::testutil
