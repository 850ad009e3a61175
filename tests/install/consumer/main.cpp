// An application outside the project: opens a .svo file through the installed package.
#include <svo/format/format.h>

#include <cstdio>

int main(int argc, char** argv) {
  if (argc != 2) return 1;
  svo::format::MappedFile f;
  if (svo::format::Error e = svo::format::MappedFile::open(argv[1], &f)) {
    std::fprintf(stderr, "%s\n", e.message.c_str());
    return 1;
  }
  if (svo::format::Error e = f.view().validateFull()) {
    std::fprintf(stderr, "%s\n", e.message.c_str());
    return 1;
  }
  std::printf("levels=%u leaves=%llu\n", f.view().levelCount(),
              static_cast<unsigned long long>(f.view().header().leaf_count));
  return 0;
}
