#pragma once
/// Model selection among candidate effects: each candidate's calibrated misfit is charged for
/// its parameters by an information criterion (BIC by default), the candidates are ranked,
/// and a verdict says which effect is resolved, or that none is, why, and which measurement
/// would resolve it. Also, per candidate, which experiments it fixes and which it leaves.
///   Selection s = select_effect(summarize(baseline), candidates, coverage(dataset));
///   s.verdict.statement
/// The rules and thresholds are documented in docs/calibration.md ("Choosing the effect").
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "granevo/calibration/comparison.hpp"
#include "granevo/calibration/dataset.hpp"
#include "granevo/calibration/locate.hpp"

namespace granevo::calibration {

enum class Criterion { Bic, Aicc };
[[nodiscard]] std::string criterion_name(Criterion c);  ///< "BIC", "AICc"
[[nodiscard]] Criterion parse_criterion(const std::string& name, const std::string& where = "criterion");

/// -2 ln L + k ln n (BIC) or -2 ln L + 2k + 2k(k+1)/(n-k-1) (AICc; +inf when n <= k + 1).
/// k = parameters fitted beyond the base model, n = misfit bins. Throws InputError for k < 0
/// or n < 1.
[[nodiscard]] double information_criterion(double neg2_log_likelihood, int k, int n, Criterion criterion);

struct ExperimentFit {
  std::string id;
  double chi2 = 0.0;
  int n_bins = 0;
  double stress_rmse_rel = 0.0;
  /// The simulated initial packing fraction over the replicates (n = 0: not reported) and its
  /// pooled per-replicate sd: how much a candidate moved the packing against the base model.
  SampleStats packing;
  double packing_sd = 0.0;
  double neg2_log_likelihood = 0.0;  ///< this experiment's share of FitSummary::neg2_log_likelihood
};

/// What selection needs of one model's comparison with the dataset.
struct FitSummary {
  double neg2_log_likelihood = 0.0;
  double chi2 = 0.0;
  int n_bins = 0;
  double stress_rmse_rel = 0.0;
  /// sqrt(mean of volumetric_rmse^2) over the experiments that measured volumetric strain.
  std::optional<double> volumetric_rmse;
  /// sqrt(mean of modulus_rel_error^2) over the experiments with a small-strain modulus on both
  /// sides: the error an effect on contact elasticity changes most.
  std::optional<double> modulus_rmse_rel;
  /// RMS over the experiments of the modulus comparison's relative noise sd.
  std::optional<double> modulus_noise_rel;
  int n_replicates = 0;  ///< seeds per experiment (the smallest)
  NoiseBudget noise;
  std::vector<ExperimentFit> experiments;
  /// sum of z^2 of the misfit bins per observable ("stress", "volumetric_strain", ...): where
  /// the misfit is (diagonal approximation of chi2).
  std::map<std::string, double> chi2_by_observable;
  /// Measured against simulated initial packing fraction (PreparationCheck::differs: the
  /// packings do not start where the samples did, beyond noise).
  PreparationCheck preparation;
};
[[nodiscard]] FitSummary summarize(const DatasetComparison& comparison);

/// One candidate effect after calibration (parameters in user units). A failed calibration is
/// ok = false with a message; it is ranked last.
struct CandidateFit {
  std::string effect;                   ///< "a", or "a+b" for a pair
  std::vector<std::string> effects;     ///< the effects ({effect} when empty); two for a pair
  int n_parameters = 0;
  std::map<std::string, double> parameters;  ///< "parameter" (one effect) or "effect.parameter" (pairs)
  std::vector<std::string> signatures;  ///< from the effects' descriptions
  FitSummary after;
  bool ok = true;
  std::string message;
  /// Stopped at the screening of a staged diagnosis (not fitted on the full design): only
  /// its optimistic bound is known, in -2 ln L on the fit seeds (before the parameter charge).
  bool screened_out = false;
  double optimistic_gain = 0.0;
  /// Systematic misfits still significant after the candidate (remaining_failures of its
  /// judged comparison): a candidate that leaves one is not resolved.
  std::vector<std::string> remaining_failures;
  /// Fitted parameters at an end of their range (ParameterSpace::at_range_edge).
  std::vector<std::string> at_range_edge;
};

/// What the dataset measures, for recommending what to measure next.
struct DataCoverage {
  int n_experiments = 0;
  bool volumetric_all = false;        ///< every experiment has volumetric strain
  int n_pressures = 0;                ///< distinct confining pressures
  double pressure_ratio = 1.0;        ///< largest / smallest confining pressure
  double min_final_strain = 0.0;      ///< the shortest curve's last strain
  int min_small_strain_points = 0;    ///< fewest points any curve has in [0, small_strain_upper]
  int n_strain_rates = 0;
  bool unload_reload = false;         ///< some experiment has an unload-reload cycle
  int n_packing_measured = 0;         ///< experiments with a measured initial packing fraction
};

struct SelectionOptions {
  /// A candidate "changes the preparation" when it moves the simulated initial packing
  /// fraction of some experiment by more than this many standard errors from the base model.
  double packing_shift_z = 3.0;
  Criterion criterion = Criterion::Bic;
  /// Resolved needs criterion(base) - criterion(best) >= resolve_threshold (10: "very strong"
  /// on Kass & Raftery's scale for 2 ln B) ...
  double resolve_threshold = 10.0;
  /// ... and criterion(runner-up) - criterion(best) >= runner_up_margin (6: "strong").
  double runner_up_margin = 6.0;
  /// An experiment is within noise when P(chi2_n >= chi2) >= fit_alpha. Whether a candidate
  /// leaves any experiment beyond noise is judged on the p-values Holm-adjusted over its
  /// experiments (family-wise rate fit_alpha); fixed / worsened use the raw p-values.
  double fit_alpha = 0.01;
  /// Per-experiment chi2 change that counts as improved / worsened.
  double experiment_delta_chi2 = 4.0;
  /// Scale misfit differences by the best candidate's chi2 per degree of freedom (>= 1).
  bool model_discrepancy = true;
  /// A winner "raises" the small-strain modulus error when it grows beyond
  /// before x (1 + modulus_tolerance_rel) + modulus_tolerance_abs, and the stress error
  /// likewise with the stress tolerances.
  double modulus_tolerance_rel = 0.05;
  double modulus_tolerance_abs = 0.01;
  double stress_tolerance_rel = 0.02;
  double stress_tolerance_abs = 0.002;
  /// ... and, where at least 3 experiments are compared on both sides, beyond the scatter of
  /// the per-experiment changes of the stress error: their mean > stress_raise_z x its
  /// standard error (a paired test; a rise that one noisy experiment makes is no rise).
  double stress_raise_z = 2.0;
  /// A significant trend left after a candidate counts as a remaining systematic misfit when
  /// the residual it predicts reaches this size somewhere in the data (relative quantities:
  /// modulus, peak, stress bias) ...
  double material_misfit_rel = 0.05;
  /// ... or, for the volumetric strain bias, this strain.
  double material_misfit_volumetric = 1e-3;
  /// Coverage rules: pressures spanning less than this ratio call for a wider range ...
  double wide_pressure_ratio = 3.0;
  /// ... curves ending below this strain call for larger strains ...
  double large_strain = 0.03;
  /// ... and fewer points than this below small_strain_upper for denser small-strain sampling.
  int small_strain_points = 4;
  double small_strain_upper = 0.0025;
  void validate() const;
};

[[nodiscard]] DataCoverage coverage(const Dataset& dataset, const SelectionOptions& options = {});

enum class ExperimentChange { Fixed, Improved, Unchanged, Worsened, Fine };
[[nodiscard]] std::string change_name(ExperimentChange c);  ///< "fixed", "improved", ...

/// fixed: beyond noise before, within after; improved / worsened: chi2 falls / rises by at
/// least experiment_delta_chi2 (and not fixed); fine: within noise before and after and no
/// such change; unchanged: otherwise (still beyond noise).
struct ExperimentOutcome {
  std::string id;
  double chi2_before = 0.0, chi2_after = 0.0;
  int n_bins = 0;
  double p_before = 1.0, p_after = 1.0;
  /// p_after, Holm-adjusted over the candidate's experiments: an experiment is "left beyond
  /// noise" (RankedEffect::leaves) when this is below fit_alpha.
  double p_after_adjusted = 1.0;
  double error_before = 0.0, error_after = 0.0;  ///< stress_rmse_rel
  double misfit_before = 0.0, misfit_after = 0.0;  ///< this experiment's -2 ln L (ExperimentFit::neg2_log_likelihood)
  ExperimentChange change = ExperimentChange::Unchanged;
};

struct RankedEffect {
  std::string effect;
  std::vector<std::string> effects;  ///< the effects of the model (two for a pair)
  std::map<std::string, double> parameters;
  int n_parameters = 0;
  bool ok = true;
  std::string message;
  /// "fitted" (fitted and judged), "screened_out" (only bounded) or "failed".
  std::string status = "fitted";
  /// Screened out: what it could gain at most after its charge (same units as delta_criterion).
  std::optional<double> optimistic_delta;
  /// delta_criterion before the model-discrepancy scaling (Selection::dispersion).
  double delta_criterion_unscaled = 0.0;
  /// The observable whose misfit fell most ("stress", "volumetric_strain", ...) and its share
  /// of the fall (diagonal approximation).
  std::string gain_from;
  double gain_share = 0.0;
  bool lowers_stress_error = false;
  /// The whole-curve stress error or the small-strain modulus error grows beyond its
  /// tolerance (SelectionOptions): such a candidate cannot be resolved, whatever its gain.
  bool raises_stress_error = false;
  bool raises_modulus_error = false;
  std::vector<std::string> remaining_failures;
  /// Fitted parameters at an end of their range (ParameterSpace::at_range_edge).
  std::vector<std::string> at_range_edge;
  /// The largest move of the simulated initial packing fraction against the base model (the
  /// experiment, the shift and its z): a candidate that changes the packing may stand for a
  /// preparation difference the dataset cannot rule out when it does not measure phi.
  std::string packing_shift_experiment;
  double packing_shift = 0.0, packing_shift_z = 0.0;
  double error_before = 0.0, error_after = 0.0;  ///< overall stress_rmse_rel
  std::optional<double> volumetric_error_before, volumetric_error_after;  ///< FitSummary::volumetric_rmse
  std::optional<double> modulus_error_before, modulus_error_after;        ///< FitSummary::modulus_rmse_rel
  double misfit_before = 0.0, misfit_after = 0.0;  ///< -2 ln L
  double criterion = 0.0;        ///< +inf when failed
  double delta_criterion = 0.0;  ///< criterion(base) - criterion: > 0 is better than the base
  std::vector<ExperimentOutcome> experiments;
  std::vector<std::string> fixes, leaves, worsens;  ///< leaves: still beyond noise after
};

/// A measurement to make next, as a code and a sentence. Codes: more_seeds, larger_packings,
/// more_precise_measurements, volumetric_strain, unload_reload_cycle, wider_pressure_range,
/// larger_strain, small_strain_sampling, second_strain_rate.
struct Recommendation {
  std::string measurement;
  std::string reason;
};

/// kind: "resolved", "partially_explains", "ambiguous", "preparation_differs", "improvement_within_noise",
/// "model_fits_within_noise" or "no_candidate_explains_misfit" (docs/calibration.md, section 7).
struct Verdict {
  bool resolved = false;
  std::string effect;
  std::string kind;
  std::string statement;
  std::vector<Recommendation> recommendations;
};

struct Selection {
  Criterion criterion = Criterion::Bic;
  /// Model discrepancy: chi2 per degree of freedom of the best-fitting candidate, at least 1.
  /// Every misfit difference is divided by it before the parameter charge (quasi-likelihood):
  /// with a model that is wrong in ways no candidate fixes, the seed noise alone would turn
  /// any partial improvement into "very strong evidence".
  double dispersion = 1.0;
  FitSummary baseline;
  double baseline_criterion = 0.0;
  double baseline_p_value = 1.0;
  std::vector<RankedEffect> ranking;  ///< best first
  Verdict verdict;
};

/// Ranks candidates and decides. Candidates compared on other bins than the baseline
/// (n_bins differs) are marked failed. Throws InputError for invalid options.
[[nodiscard]] Selection select_effect(const FitSummary& baseline, const std::vector<CandidateFit>& candidates,
                                      const DataCoverage& coverage, const SelectionOptions& options = {});

/// The statements of the significant trends of `report` whose predicted residual is material
/// (SelectionOptions::material_misfit_*): what a model still gets wrong systematically.
[[nodiscard]] std::vector<std::string> remaining_failures(const FailureReport& report, const SelectionOptions& options = {});

/// Per-experiment before/after classification (exposed for `calibrate`).
[[nodiscard]] std::vector<ExperimentOutcome> experiment_outcomes(const FitSummary& before, const FitSummary& after,
                                                                 const SelectionOptions& options = {});

[[nodiscard]] nlohmann::json to_json(const FitSummary& f);
/// {"criterion", "baseline", "ranking": [{effect, parameters, error_before, error_after,
/// criterion, delta_criterion, fixes, leaves, ...}], "verdict": {...}}
[[nodiscard]] nlohmann::json to_json(const Selection& s);

}  // namespace granevo::calibration
