// `handclaspd migrate-store` (db/migrate_store.h does the work):
//
//   handclaspd migrate-store --from FILE.db --to postgresql://USER@HOST:PORT/DB
//                            [--db-password-file F] [--lock-timeout-ms 10000]
//       copies every row of a SQLite store into an EMPTY PostgreSQL database
//       in one transaction and verifies the copy before it commits (row
//       counts per table, every row value for value, every calibration's
//       point-set hash recomputed from the copied points). An older FILE is
//       first brought to the latest schema, as handclaspd's start would. The
//       password comes from --db-password-file or PGPASSFILE, never from the
//       command line. Exit 0 copied and verified, 1 refused or failed (a
//       non-empty target, not a handclasp file, a finding: nothing is
//       committed then), 2 bad arguments.
#pragma once

namespace handclasp::server {

// argv[1] is "migrate-store".
int RunMigrateStoreCommand(int argc, char** argv);

}  // namespace handclasp::server
