# File formats of the client: CSV of handclasp points. No network, no solving.
add_library(handclasp_io
  points_csv.cc
)
target_include_directories(handclasp_io PUBLIC ${PROJECT_SOURCE_DIR})
# Only the header-only parts of core (status.h, point_pair.h) are used, so the
# library depends on Eigen, not on handclasp_core's compiled code.
target_link_libraries(handclasp_io PUBLIC Eigen3::Eigen)
handclasp_warnings(handclasp_io)
