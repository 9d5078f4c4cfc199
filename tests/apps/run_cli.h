// Runs the tunnelsam binary (TUNNELSAM_BIN, defined for the CLI tests) with arguments,
// stdout and stderr merged; `prefix` goes before the binary (e.g. a `timeout` command).
#pragma once

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace tunnelsam::test {

struct RunResult {
  int code;
  std::string out;
};

inline RunResult RunCli(const std::string& args, const std::string& prefix = "") {
  const std::string cmd = prefix + std::string(TUNNELSAM_BIN) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  std::array<char, 4096> buf;
  while (size_t n = fread(buf.data(), 1, buf.size(), p)) out.append(buf.data(), n);
  const int status = pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

}  // namespace tunnelsam::test
