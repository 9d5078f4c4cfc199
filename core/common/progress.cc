#include "core/common/progress.h"

#include <unistd.h>

#include <algorithm>

namespace tunnelsam {

ProgressBar::ProgressBar(std::string label, size_t total, std::FILE* out)
    : label_(std::move(label)),
      total_(std::max<size_t>(total, 1)),
      out_(out),
      tty_(isatty(fileno(out)) != 0),
      start_(std::chrono::steady_clock::now()) {}

ProgressBar::~ProgressBar() {
  if (!finished_ && tty_ && last_width_ >= 0) std::fputc('\n', out_);
}

void ProgressBar::Update(size_t done) {
  done = std::min(done, total_);
  const double frac = static_cast<double>(done) / static_cast<double>(total_);
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double eta = frac > 0 ? elapsed * (1.0 - frac) / frac : 0.0;
  if (tty_) {
    constexpr int kBar = 30;
    const int width = static_cast<int>(frac * kBar);
    if (width == last_width_ && done != total_) return;
    last_width_ = width;
    std::fprintf(out_, "\r%s [%s%s] %3.0f%% %zu/%zu  %.1fs, eta %.1fs", label_.c_str(),
                 std::string(width, '#').c_str(), std::string(kBar - width, '.').c_str(),
                 100 * frac, done, total_, elapsed, eta);
  } else {
    const int decile = static_cast<int>(frac * 10);
    if (decile == last_decile_) return;
    last_decile_ = decile;
    std::fprintf(out_, "%s: %3d%% (%zu/%zu) %.1fs\n", label_.c_str(), decile * 10, done, total_,
                 elapsed);
  }
  std::fflush(out_);
}

void ProgressBar::Finish() {
  if (finished_) return;
  Update(total_);
  if (tty_) std::fputc('\n', out_);
  finished_ = true;
}

}  // namespace tunnelsam
