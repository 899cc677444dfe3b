# What every layer shares and that needs nothing but the standard library: the
# one error type (status.h) with its reasons (error_reason.h) and the API's
# resource names (resource_names.h).
# Its own target so that db/ and client/ use it without linking Ceres.
add_library(handclasp_common status.cc error_reason.cc resource_names.cc)
target_include_directories(handclasp_common PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
handclasp_warnings(handclasp_common)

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
  position_groups.cc
  advice.cc
  tool_fit/profile.cc
  tool_fit/search.cc
  tool_fit/report.cc
  tool_fit/solve.cc
)
target_include_directories(handclasp_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handclasp_core PUBLIC handclasp_common Eigen3::Eigen Ceres::ceres)
handclasp_warnings(handclasp_core)
