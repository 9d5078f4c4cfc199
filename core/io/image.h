// 8-bit grey images through OpenCV, kept out of public headers as plain buffers.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/common/status.h"

namespace tunnelsam {

struct GrayImage {
  int width = 0, height = 0;
  std::vector<uint8_t> data;  // row-major
  uint8_t at(int x, int y) const { return data[static_cast<size_t>(y) * width + x]; }
};

// Reads any image OpenCV decodes and converts it to 8-bit grey. Missing, empty or
// undecodable files are errors naming the file.
Status ReadGrayImage(const std::string& path, GrayImage* out);
Status WriteGrayImage(const std::string& path, const GrayImage& img);

}  // namespace tunnelsam
