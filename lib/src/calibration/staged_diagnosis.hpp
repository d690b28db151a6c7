#pragma once
// Internal: the staged strategy of calibration::diagnose (staged_diagnosis.cpp).
#include "granevo/calibration/diagnosis.hpp"

namespace granevo::calibration::detail {

/// The screening design (subset of experiments, smaller packings); `info` receives it as JSON.
[[nodiscard]] Dataset screening_dataset(ExperimentSimulator& sim, const Dataset& data, const ModelSpec& base,
                                        const ScreeningDesign& design, nlohmann::json* info);

[[nodiscard]] Diagnosis diagnose_staged(ExperimentSimulator& simulator, const Dataset& dataset, const ModelSpec& base,
                                        const std::vector<EffectDescription>& candidates, const DiagnosisOptions& options);

}  // namespace granevo::calibration::detail
