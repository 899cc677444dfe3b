// A fresh, empty PostgreSQL database for one test, in the throw-away cluster
// deploy/pg-cluster.sh started (deploy/test.sh does that and exports
// HANDCLASP_TEST_PG_URI, a URI to that cluster's `postgres` database, and
// PGPASSFILE). The database is dropped again by the destructor (WITH FORCE:
// a server that still holds connections does not keep it alive).
//
// Without HANDCLASP_TEST_PG_URI, Available() is false and the tests that
// need PostgreSQL skip with a message (deploy/test.sh fails a CI run on any
// skip, so in CI they always run).
#pragma once

#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <pqxx/pqxx>
#include <random>
#include <stdexcept>
#include <string>

namespace handclasp::testing {

class PgTestDatabase {
 public:
  static bool Available() { return !AdminUri().empty(); }
  static std::string AdminUri() {
    const char* uri = std::getenv("HANDCLASP_TEST_PG_URI");
    return uri == nullptr ? std::string() : std::string(uri);
  }
  static constexpr const char* kUnavailableMessage =
      "no PostgreSQL test cluster: run deploy/test.sh, or deploy/pg-cluster.sh start DIR and "
      "source DIR/env";

  PgTestDatabase() {
    static std::atomic<int> counter{0};
    std::random_device random;
    name_ = "hc_t_" + std::to_string(::getpid()) + "_" + std::to_string(counter++) + "_" +
            std::to_string(random() % 1000000);
    Admin("CREATE DATABASE " + name_);
    const std::string admin = AdminUri();
    const size_t slash = admin.rfind('/');
    const size_t query = admin.find('?', slash);
    uri_ = admin.substr(0, slash + 1) + name_ +
           (query == std::string::npos ? std::string() : admin.substr(query));
  }
  ~PgTestDatabase() {
    try {
      Admin("DROP DATABASE IF EXISTS " + name_ + " WITH (FORCE)");
    } catch (const std::exception&) {
      // The cluster may be down on purpose (a restart test); deploy/test.sh
      // removes the whole cluster at the end anyway.
    }
  }
  PgTestDatabase(const PgTestDatabase&) = delete;
  PgTestDatabase& operator=(const PgTestDatabase&) = delete;

  // libpq URI of this database (same user and host as the cluster's URI).
  const std::string& uri() const { return uri_; }
  const std::string& name() const { return name_; }

  // Runs one statement outside a transaction on the cluster's `postgres`
  // database.
  static void Admin(const std::string& sql) {
    pqxx::connection c(AdminUri());
    pqxx::nontransaction tx(c);
    tx.exec(sql);
  }

 private:
  std::string name_;
  std::string uri_;
};

}  // namespace handclasp::testing
