// Minimal latency benchmark harness: runs a callable in batches and reports the median and
// p99 of the per-call time over batches, plus the machine it ran on.
#pragma once

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

namespace tunnelsam::bench {

inline std::string MachineDescription() {
  std::ifstream f("/proc/cpuinfo");
  std::string line, model = "unknown CPU";
  while (std::getline(f, line)) {
    if (line.rfind("model name", 0) == 0) {
      model = line.substr(line.find(':') + 2);
      break;
    }
  }
  return model + ", " + std::to_string(std::thread::hardware_concurrency()) + " cores";
}

// Calls fn(i) batches*per_batch times; returns {median, p99} per call in nanoseconds.
template <class F>
std::pair<double, double> Measure(const char* name, F&& fn, int batches = 200, int per_batch = 50) {
  std::vector<double> ns;
  ns.reserve(batches);
  int k = 0;
  for (int b = 0; b < batches; ++b) {
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < per_batch; ++i) fn(k++);
    const auto t1 = std::chrono::steady_clock::now();
    ns.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / per_batch);
  }
  std::sort(ns.begin(), ns.end());
  const double med = ns[ns.size() / 2], p99 = ns[std::min(ns.size() - 1, ns.size() * 99 / 100)];
  std::printf("%-44s median %10.1f ns   p99 %10.1f ns\n", name, med, p99);
  return {med, p99};
}

}  // namespace tunnelsam::bench
