#pragma once
/// Noise-aware selection for an expensive, noisy fitness: racing (more replicates only for the
/// candidates whose side of the selection boundary is uncertain) and the final stage's
/// ranking (the winner of a re-measurement and the probability that it is truly better than
/// the runner-up). Pure statistics on replicate values; the campaign decides what to run.
/// docs/optimizer.md, "Noise-aware selection".
///   auto more = racing_candidates(values, mu, pooled_noise_sd(values), {.max_replicates = 4});
///   FinalRanking r = rank_final(final_values);  // r.winner, r.probability_winner_better
#include <vector>

namespace granevo::opt {

/// Mean, standard deviation (n - 1) and count of one candidate's replicate values.
struct ReplicateStats {
  int n = 0;
  double mean = 0.0;
  double sd = 0.0;
};
[[nodiscard]] ReplicateStats replicate_stats(const std::vector<double>& values);

/// The per-replicate noise standard deviation pooled over every candidate with at least two
/// values (sum of squared deviations / sum of (n - 1)); 0 when none has two.
[[nodiscard]] double pooled_noise_sd(const std::vector<std::vector<double>>& values);

struct RacingOptions {
  int max_replicates = 4;       ///< a candidate gets no more than this many values
  double confidence_z = 1.0;    ///< half-width of a candidate's interval in standard errors
};

/// The candidates (indices) that need one more replicate for a (mu, lambda) selection of the
/// lowest means: those whose interval mean +- z noise_sd / sqrt(n) contains the boundary
/// between the mu-th and (mu+1)-th lowest means, and that have fewer than max_replicates
/// values. Candidates without values (failed) are never raced. Empty when the selection is
/// decided (or noise_sd is 0). Throws InputError for mu outside [1, candidates - 1].
[[nodiscard]] std::vector<int> racing_candidates(const std::vector<std::vector<double>>& values, int mu,
                                                 double noise_sd, const RacingOptions& options = {});

/// The re-measured finalists, lowest mean first (minimisation; negate values to maximise).
struct FinalRanking {
  std::vector<int> order;            ///< candidate indices, best first
  std::vector<double> means, stderrs;  ///< per candidate (input order); stderr from the pooled sd
  double pooled_sd = 0.0;
  int winner = -1, runner_up = -1;
  /// P(winner's true mean < runner-up's) under a normal model with the pooled per-replicate
  /// noise: Phi((m_runner - m_winner) / sqrt(se_w^2 + se_r^2)); 1 with a single finalist.
  double probability_winner_better = 1.0;
  /// The same with the finalists' means shrunk towards their common mean by empirical Bayes
  /// (the spread of the true means estimated as tau^2 = max(0, var(means) - mean se^2), each
  /// mean pulled in by se^2 / (tau^2 + se^2)): the finalists are chosen as the best of many
  /// noisy values, so their spread is partly noise, and when it is all noise (tau = 0) the
  /// winner is no more likely than not to be better (0.5). Needs 3 or more finalists (else
  /// equal to the plain probability).
  double probability_winner_better_shrunk = 1.0;
  double tau = 0.0;  ///< the estimated spread (standard deviation) of the finalists' true means
};
[[nodiscard]] FinalRanking rank_final(const std::vector<std::vector<double>>& values);

/// Standard normal cumulative distribution function.
[[nodiscard]] double normal_cdf(double x);

}  // namespace granevo::opt
