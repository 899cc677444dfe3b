# File formats of the client: CSV of handclasp points. No network, no solving.
add_library(handclasp_io
  points_csv.cc
)
target_include_directories(handclasp_io PUBLIC ${PROJECT_SOURCE_DIR})
# Only the error type (handclasp_common) and the header-only point_pair.h of
# core are used, so the library does not depend on Ceres.
target_link_libraries(handclasp_io PUBLIC handclasp_common Eigen3::Eigen)
handclasp_warnings(handclasp_io)
