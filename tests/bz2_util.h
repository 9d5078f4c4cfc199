// Whole-file bzip2 decompression for tests that edit a shipped `.bag.bz2` (link BZip2::BZip2).
#pragma once

#include <bzlib.h>

#include <cstdio>
#include <string>
#include <vector>

namespace tunnelsam::test {

// The decompressed bytes of `path`; false if it is not a complete bzip2 stream.
inline bool Bunzip2File(const std::string& path, std::string* out) {
  FILE* in = std::fopen(path.c_str(), "rb");
  if (!in) return false;
  int err = BZ_OK;
  BZFILE* bz = BZ2_bzReadOpen(&err, in, 0, 0, nullptr, 0);
  out->clear();
  std::vector<char> buf(1 << 16);
  while (err == BZ_OK) {
    const int n = BZ2_bzRead(&err, bz, buf.data(), static_cast<int>(buf.size()));
    if (n > 0) out->append(buf.data(), static_cast<size_t>(n));
  }
  const bool ok = err == BZ_STREAM_END;
  BZ2_bzReadClose(&err, bz);
  std::fclose(in);
  return ok;
}

}  // namespace tunnelsam::test
