#pragma once
/// What the compare / diagnose / calibrate commands write for people: comparison.json, the
/// data behind the overlay plots (measurement and each model's seed band), the calibration
/// history as a table, and plain-language reports (Markdown) that say where a model fails,
/// which effect resolves it or which measurement would, and how the error fell.
///   io::write_json(out / "comparison.json", comparison_json(data, model, ev, failures, seeds));
///   io::write_text(out / "report.md", comparison_report(data, model, ev, failures));
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "granevo/calibration/dataset.hpp"
#include "granevo/calibration/diagnosis.hpp"
#include "granevo/calibration/locate.hpp"
#include "granevo/calibration/simulator.hpp"

namespace granevo::calibration {

/// comparison.json: {"status", "message", "dataset", "model", "seeds", "stress_rmse_rel" (overall),
/// "misfit", "experiments": [{"id", "stress_rmse_rel", "modulus_rel_error", "peak_rel_error",
/// windows, misfit, ...}], "where_it_fails": {...}, "failed_replicates", "core_seconds"}.
[[nodiscard]] nlohmann::json comparison_json(const Dataset& dataset, const ModelSpec& model,
                                             const ModelEvaluation& evaluation, const FailureReport& failures,
                                             const std::vector<std::uint64_t>& seeds);

/// One model's bands for an overlay plot.
struct OverlayModel {
  std::string label;
  const ModelEvaluation* evaluation = nullptr;
};

/// {"dataset", "experiments": [{"id", "confining_pressure_Pa", "measured": {"axial_strain",
/// "deviator_Pa", "volumetric_strain"}, "models": [{"label", "axial_strain", "deviator_mean_Pa",
/// "deviator_sd_Pa", "volumetric_mean", "volumetric_sd", "replicates_deviator_Pa": [[...]],
/// "stress_rmse_rel", "modulus_rel_error"}]}], "features": {...}, "trends": [...]}
/// (read by scripts/plot/calibration.py).
[[nodiscard]] nlohmann::json overlay_json(const Dataset& dataset, const std::vector<OverlayModel>& models,
                                          const FailureReport* failures = nullptr);

/// The model in one line: "stock protocol + friction (coefficient = 0.41)".
[[nodiscard]] std::string describe_model(const ModelSpec& model);

/// Markdown: overall error, per-experiment table (stress, modulus, peak, volumetric errors,
/// chi2 per bin and p), windows, the ranked failures, the significant trends in words, the
/// noise budget, and what to look at.
[[nodiscard]] std::string comparison_report(const Dataset& dataset, const ModelSpec& model,
                                            const ModelEvaluation& evaluation, const FailureReport& failures);

/// Markdown: the verdict in plain words, the ranking table, what each effect fixes and
/// leaves, recommendations (which measurement would resolve an unresolved case), where the
/// base model fails, and the cost.
[[nodiscard]] std::string diagnosis_report(const Dataset& dataset, const ModelSpec& base, const Diagnosis& diagnosis);

/// The calibration history as CSV: evaluation, batch, one column per parameter, status,
/// stress_rmse_rel, misfit, best_stress_rmse_rel, best_misfit, core_seconds.
[[nodiscard]] std::string history_csv(const CalibrationResult& result);

/// Markdown: the error falling iteration by iteration (one row per batch: best so far), the
/// fitted values, before / after per experiment, and the updated model.
[[nodiscard]] std::string calibration_report(const Dataset& dataset, const CalibrationResult& result);

}  // namespace granevo::calibration
