#pragma once
// Internal: the staged strategy of calibration::diagnose (staged_diagnosis.cpp).
#include "granevo/calibration/diagnosis.hpp"

namespace granevo::calibration::detail {

/// Every candidate at its screening points (the models the screening design must accept).
[[nodiscard]] std::vector<ModelSpec> screened_models(const ModelSpec& base, const std::vector<EffectDescription>& candidates,
                                                     int points);

/// The screening design (subset of experiments, smaller packings: the smallest the simulator
/// accepts for the base and for every model in `screened`); `info` receives it as JSON.
[[nodiscard]] Dataset screening_dataset(ExperimentSimulator& sim, const Dataset& data, const ModelSpec& base,
                                        const ScreeningDesign& design, const std::vector<ModelSpec>& screened,
                                        nlohmann::json* info);

[[nodiscard]] Diagnosis diagnose_staged(ExperimentSimulator& simulator, const Dataset& dataset, const ModelSpec& base,
                                        const std::vector<EffectDescription>& candidates, const DiagnosisOptions& options);

}  // namespace granevo::calibration::detail
