#include "core/io/image.h"

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace tunnelsam {

Status ReadGrayImage(const std::string& path, GrayImage* out) {
  if (!std::filesystem::is_regular_file(path)) {
    return Status::Error(path + ": image file does not exist");
  }
  cv::Mat m;
  try {
    m = cv::imread(path, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    return Status::Error(path + ": cannot decode image (" + e.what() + ")");
  }
  if (m.empty()) return Status::Error(path + ": cannot decode image (corrupt or unsupported)");
  if (m.channels() == 3)
    cv::cvtColor(m, m, cv::COLOR_BGR2GRAY);
  else if (m.channels() == 4)
    cv::cvtColor(m, m, cv::COLOR_BGRA2GRAY);
  if (m.depth() != CV_8U) m.convertTo(m, CV_8U, m.depth() == CV_16U ? 1.0 / 256.0 : 1.0);
  out->width = m.cols;
  out->height = m.rows;
  out->data.assign(m.datastart, m.datastart + static_cast<size_t>(m.cols) * m.rows);
  if (!m.isContinuous()) {
    for (int y = 0; y < m.rows; ++y) {
      std::copy(m.ptr<uint8_t>(y), m.ptr<uint8_t>(y) + m.cols, out->data.begin() + y * m.cols);
    }
  }
  return Status::Ok();
}

Status WriteGrayImage(const std::string& path, const GrayImage& img) {
  if (img.width <= 0 || img.height <= 0 ||
      img.data.size() != static_cast<size_t>(img.width) * img.height) {
    return Status::Error(path + ": refusing to write an image with inconsistent size");
  }
  const cv::Mat m(img.height, img.width, CV_8UC1, const_cast<uint8_t*>(img.data.data()));
  try {
    if (!cv::imwrite(path, m)) return Status::Error(path + ": cannot write image");
  } catch (const cv::Exception& e) {
    return Status::Error(path + ": cannot write image (" + e.what() + ")");
  }
  return Status::Ok();
}

}  // namespace tunnelsam
