// Unit tests of the tokens file, the role table and the loopback check.
#include "server/auth.h"

#include <gtest/gtest.h>

#include "server/sha256.h"

namespace handclasp::server {
namespace {

TEST(TokenStoreTest, ParsesRolesCellsNamesAndComments) {
  const std::string text = "# comment\n\n" + Sha256Hex("a") + " admin name=alice\n" +
                           Sha256Hex("p") + "   cell-pc cells=c1,c-2  # two cells\n" +
                           Sha256Hex("j") + " job\n";
  std::string error;
  auto store = TokenStore::Parse(text, &error);
  ASSERT_TRUE(store) << error;
  EXPECT_EQ(store->size(), 3u);
  const Principal* alice = store->Find("a");
  ASSERT_NE(alice, nullptr);
  EXPECT_EQ(alice->name, "alice");
  EXPECT_EQ(alice->role, Role::kAdmin);
  const Principal* pc = store->Find("p");
  ASSERT_NE(pc, nullptr);
  EXPECT_EQ(pc->cells, (std::vector<std::string>{"c1", "c-2"}));
  EXPECT_EQ(pc->name, "token-" + Sha256Hex("p").substr(0, 8));
  EXPECT_EQ(store->Find("x"), nullptr);
  EXPECT_EQ(store->Find(""), nullptr);
  EXPECT_EQ(store->Find(Sha256Hex("a")), nullptr);  // the hash is not the token
}

TEST(TokenStoreTest, RejectsBadLinesWithTheLineNumber) {
  const std::string h = Sha256Hex("t");
  const struct {
    std::string text;
    std::string message;
  } cases[] = {
      {"plain-token admin\n", "line 1: the first field"},
      {"\n" + h + "\n", "line 2: expected"},
      {h + " root\n", "unknown role 'root'"},
      {h + " cell-pc\n", "needs cells="},
      {h + " engineer cells=c1\n", "only for cell-pc"},
      {h + " cell-pc cells=C1\n", "bad cell id"},
      {h + " admin colour=red\n", "unknown field"},
      {h + " admin name=\n", "name= must have"},
      {h + " admin\n" + h + " job\n", "line 2: the same token hash"},
      {std::string(64, 'A') + " admin\n", "64 lower-case hex"},
  };
  for (const auto& c : cases) {
    std::string error;
    EXPECT_FALSE(TokenStore::Parse(c.text, &error)) << c.text;
    EXPECT_NE(error.find(c.message), std::string::npos) << error;
  }
}

TEST(AuthorizeTest, CellPcOnlyOnItsCells) {
  Principal pc{"pc", Role::kCellPc, {"c1"}};
  EXPECT_TRUE(Authorize(pc, "AddPoints", {"c1"}).ok());
  EXPECT_EQ(Authorize(pc, "AddPoints", {"c2"}).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(Authorize(pc, "AddPoints", {""}).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(Authorize(pc, "CompareCalibrations", {"c1", "c2"}).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(Authorize(pc, "ListCells", {}).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(Authorize(pc, "SolveSession", {"c1"}).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
}

TEST(AuthorizeTest, UnknownMethodsAreDeniedEvenToTheAdmin) {
  Principal admin{"root", Role::kAdmin, {}};
  EXPECT_TRUE(Authorize(admin, "CreateCell", {"c9"}).ok());
  EXPECT_EQ(Authorize(admin, "DropEverything", {}).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
}

TEST(CellOfResourceTest, Forms) {
  EXPECT_EQ(CellOfResource("cells/c1"), "c1");
  EXPECT_EQ(CellOfResource("cells/c1/sessions/3/points/4"), "c1");
  EXPECT_EQ(CellOfResource("c1"), "c1");
  EXPECT_EQ(CellOfResource("cells/C1/sessions/3"), "");
  EXPECT_EQ(CellOfResource("cells//x"), "");
  EXPECT_EQ(CellOfResource(""), "");
}

TEST(IsLoopbackAddressTest, OnlyLoopback) {
  for (const char* a : {"127.0.0.1:50051", "127.1.2.3:0", "localhost:1", "[::1]:5", "unix:/tmp/s",
                        "ipv4:127.0.0.1:9"}) {
    EXPECT_TRUE(IsLoopbackAddress(a)) << a;
  }
  for (const char* a : {"0.0.0.0:50051", "[::]:1", "10.0.0.1:1", "192.168.1.2:3", "example.com:1",
                        "127.0.0.1.evil.com:1", "127.0.0.256:1", ":50051", "128.0.0.1:1"}) {
    EXPECT_FALSE(IsLoopbackAddress(a)) << a;
  }
}

}  // namespace
}  // namespace handclasp::server
