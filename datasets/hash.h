// Stateless hashing for procedural textures and scene randomness (SplitMix64 finaliser):
// the same inputs always give the same value, independent of evaluation order or threads.
#pragma once

#include <cstdint>

namespace tunnelsam {

inline uint64_t Mix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// Uniform in [0, 1) from a hash.
inline double UnitFromHash(uint64_t h) { return (h >> 11) * (1.0 / 9007199254740992.0); }

// Hash of a 2D integer cell under a seed.
inline uint64_t CellHash(uint64_t seed, int64_t a, int64_t b) {
  return Mix64(seed ^ Mix64(static_cast<uint64_t>(a) * 73856093ULL ^
                            static_cast<uint64_t>(b) * 19349663ULL));
}

}  // namespace tunnelsam
