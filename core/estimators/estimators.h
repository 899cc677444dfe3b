// Factories of the concrete estimators (private to core/; use MakeEstimator).
#pragma once

#include <memory>

#include "core/estimator.h"

namespace handclasp::internal {

std::unique_ptr<Estimator> MakeOptimalEstimator();
std::unique_ptr<Estimator> MakePaperEstimator();
std::unique_ptr<Estimator> MakeRobustEstimator();

}  // namespace handclasp::internal
