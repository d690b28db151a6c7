#pragma once
/// SplitMix64's finaliser: one well-mixed 64-bit value from another. granevo derives every
/// reproducible seed with it (campaign replicates, packing attempts, simulator seeds).
///   const std::uint64_t seed = granevo::splitmix64(base ^ index);
#include <cstdint>

namespace granevo {

[[nodiscard]] constexpr std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

}  // namespace granevo
