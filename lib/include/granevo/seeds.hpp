#pragma once
/// Every reproducible seed granevo uses, derived in one place (header-only, so that every
/// module can use it without a link dependency): the replicate lists of the calibration
/// commands and the triaxial command, the engine seed of a calibration replicate, the packing
/// seeds of a campaign, the replacement seed of a failed replicate, and the three LIGGGHTS
/// seeds of one packing attempt. Changing a formula here changes every result: the unit test
/// `seeds are the ones every module used before` pins them.
///   const auto list = seeds::replicates(1, 4);                    // 1, 2, 3, 4
///   const std::uint64_t s = seeds::for_experiment("tri_p040k", 1);  // the packing of replicate 1
///   const std::uint64_t r = seeds::replacement(s, 1);               // if that packing failed
#include <array>
#include <cstdint>
#include <string_view>
#include <vector>

#include "granevo/splitmix.hpp"

namespace granevo::seeds {

/// FNV-1a, 64 bit: a stable hash of a text (an experiment id, a run identity).
[[nodiscard]] constexpr std::uint64_t fnv1a(std::string_view text, std::uint64_t basis = 1469598103934665603ULL) {
  std::uint64_t h = basis;
  for (unsigned char c : text) h = (h ^ c) * 1099511628211ULL;
  return h;
}

/// `count` replicate seeds starting at `first`: first, first + 1, ... (the same list for the
/// same first seed: common random numbers across models and candidates).
[[nodiscard]] inline std::vector<std::uint64_t> replicates(std::uint64_t first, int count) {
  std::vector<std::uint64_t> out;
  for (int i = 0; i < count; ++i) out.push_back(first + static_cast<std::uint64_t>(i));
  return out;
}

/// The engine seed of replicate `seed` of a calibration experiment: mixed with the experiment
/// id so that experiments do not share packings (their seed noise is independent, as the
/// misfit assumes), the same for every model (common random numbers). In [1, 4e9].
[[nodiscard]] constexpr std::uint64_t for_experiment(std::string_view experiment_id, std::uint64_t seed) {
  return splitmix64(seed ^ fnv1a(experiment_id)) % 4000000000ULL + 1;
}

/// The packing seed of replicate `replicate` of a campaign candidate. With common random
/// numbers every candidate's replicate r uses the same packing; otherwise each (generation,
/// candidate, replicate) draws its own. In [10007, 2e9 + 10007) (LIGGGHTS wants > 10000).
[[nodiscard]] constexpr std::uint64_t campaign_replicate(std::uint64_t campaign_seed, long generation, int candidate,
                                                         int replicate, bool common_random_numbers) {
  std::uint64_t h = splitmix64(campaign_seed * 1000003ULL + static_cast<std::uint64_t>(replicate));
  if (!common_random_numbers)
    h = splitmix64(h ^ splitmix64(static_cast<std::uint64_t>(generation) * 7919ULL + static_cast<std::uint64_t>(candidate)));
  return 10007 + h % 2000000000ULL;
}

/// The packing seed of replicate `replicate` of a campaign's final stage: fresh packings,
/// never used by the search (a stream of their own). In [10007, 2e9 + 10007).
[[nodiscard]] constexpr std::uint64_t campaign_final(std::uint64_t campaign_seed, int replicate) {
  return 10007 + splitmix64(splitmix64(campaign_seed * 1000003ULL + 0xF1A1ULL) ^ static_cast<std::uint64_t>(replicate)) %
                     2000000000ULL;
}

/// A replicate seed mixed with a shape's hash (replicates without common random numbers).
[[nodiscard]] constexpr std::uint64_t for_shape(std::uint64_t seed, std::uint64_t shape_hash) {
  return splitmix64(seed ^ shape_hash);
}

/// The engine seed that replaces a replicate whose packing failed (no consolidation,
/// interlocked clumps, platens that disagree): attempt 1, 2, ... of replicate `engine_seed`.
/// Deterministic, so a replaced replicate is the same in every run of the same command.
[[nodiscard]] constexpr std::uint64_t replacement(std::uint64_t engine_seed, int attempt) {
  return splitmix64(engine_seed * 0x9e3779b97f4a7c15ULL ^ (0x7265706c61636500ULL + static_cast<std::uint64_t>(attempt))) %
             4000000000ULL +
         1;
}

/// The smallest prime >= n (LIGGGHTS' random generators want prime seeds).
[[nodiscard]] constexpr std::uint32_t next_prime(std::uint32_t n) {
  auto is_prime = [](std::uint32_t k) {
    if (k < 2) return false;
    for (std::uint32_t d = 2; static_cast<std::uint64_t>(d) * d <= k; ++d)
      if (k % d == 0) return false;
    return true;
  };
  while (!is_prime(n)) ++n;
  return n;
}

namespace detail {
constexpr std::uint32_t prime_from(std::uint64_t h) { return next_prime(static_cast<std::uint32_t>(10007 + h % 2000000000ULL)); }
}  // namespace detail

/// The three LIGGGHTS seeds (insertion, orientation, spare) of packing attempt `attempt` of a
/// run with seed `seed`: primes above 10000, as LIGGGHTS' random generators want.
[[nodiscard]] constexpr std::array<std::uint32_t, 3> deck(std::uint64_t seed, int attempt) {
  const std::uint64_t base = splitmix64(seed * 1000003ULL + static_cast<std::uint64_t>(attempt));
  return {detail::prime_from(splitmix64(base + 1)), detail::prime_from(splitmix64(base + 2)),
          detail::prime_from(splitmix64(base + 3))};
}

}  // namespace granevo::seeds
