// The maintenance subcommands of handclaspd (db/backup.h does the work):
//
//   handclaspd backup --db FILE --to OUT.db [--pages-per-step N] [--step-sleep-ms MS]
//       a consistent online copy of the store, also while a server serves
//       writes on FILE; OUT.db must not exist. Exit 0 done, 2 bad arguments
//       or OUT.db exists, 1 the copy failed.
//   handclaspd verify-store --db FILE [--format text|json]
//       checks integrity, the append-only chains and every calibration's
//       point-set hash. Exit 0 clean, 3 findings (each printed with its check
//       and the resource), 2 bad arguments, 1 the file cannot be checked.
#pragma once

#include <string>
#include <vector>

#include "db/backup.h"

namespace handclasp::server {

// The hash the server records for a point set (server/solve.h), over the
// points as a maintenance command reads them back (verify-store, and
// migrate-store on the target).
std::string StoredPointSetSha256(const std::vector<db::PointSetEntry>& entries);

// argv[1] is the subcommand's name.
int RunBackupCommand(int argc, char** argv);
int RunVerifyStoreCommand(int argc, char** argv);

}  // namespace handclasp::server
