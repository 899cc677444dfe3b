# The store: SQLite behind the Store interface (db/store.h). No gRPC, no
# proto, no Ceres: plain C++ structs over SQLite.
add_library(handclasp_db
  records.cc
  sqlite_connection.cc
  sqlite_checkpointer.cc
  migrations.cc
  audit.cc
  request_log.cc
  store_contract.cc
  sqlite_rows.cc
  sqlite_store.cc
  sqlite_cells.cc
  sqlite_points.cc
  sqlite_calibrations.cc
  sqlite_backup.cc
  verify.cc
)
target_include_directories(handclasp_db PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handclasp_db PUBLIC handclasp_common SQLite::SQLite3 Threads::Threads)
handclasp_warnings(handclasp_db)
