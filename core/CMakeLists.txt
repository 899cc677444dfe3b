# The calibration mathematics: Eigen and Ceres only, no I/O.
add_library(handclasp_core
  rotation.cc
  conventions.cc
  model.cc
  family_fit.cc
  validation.cc
  metrics.cc
  estimator.cc
  estimators/optimal.cc
  estimators/paper.cc
  estimators/robust.cc
  stats.cc
  uncertainty.cc
  diagnostics.cc
  advice.cc
)
target_include_directories(handclasp_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handclasp_core PUBLIC Eigen3::Eigen Ceres::ceres)
handclasp_warnings(handclasp_core)
