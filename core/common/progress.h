// A progress bar for long loops. On a terminal it redraws one line; otherwise (logs, CI) it
// prints a line at every 10 %, so logs stay short.
#pragma once

#include <chrono>
#include <cstdio>
#include <string>

namespace tunnelsam {

class ProgressBar {
 public:
  ProgressBar(std::string label, size_t total, std::FILE* out = stderr);
  ~ProgressBar();
  void Update(size_t done);
  void Finish();

 private:
  std::string label_;
  size_t total_;
  std::FILE* out_;
  bool tty_;
  bool finished_ = false;
  int last_decile_ = -1;
  int last_width_ = -1;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace tunnelsam
