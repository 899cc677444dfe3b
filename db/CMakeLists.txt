# The store: SQLite and PostgreSQL behind the Store interface (db/store.h).
# No gRPC, no proto, no Ceres: plain C++ structs over SQLite and libpqxx.
# PkgConfig::PQXX (libpqxx and libpq) comes from the top-level CMakeLists.txt.
add_library(handclasp_db
  records.cc
  sqlite_connection.cc
  sqlite_wal_buffer.cc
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
  migrate_store.cc
  postgres_pool.cc
  postgres_migrations.cc
  postgres_rows.cc
  postgres_listener.cc
  postgres_store.cc
  postgres_cells.cc
  postgres_points.cc
  postgres_calibrations.cc
)
target_include_directories(handclasp_db PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handclasp_db PUBLIC handclasp_common SQLite::SQLite3 PkgConfig::PQXX
                      Threads::Threads)
handclasp_warnings(handclasp_db)
