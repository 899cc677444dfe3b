// The package test's consumer: creates a cell through the installed client
// library and reads it back.
//   consumer HOST:PORT CELL_ID     (token from $HANDCLASP_TOKEN, if any)
// Exit 0 when the cell read back has the mounts it was created with.
#include <cstdlib>
#include <iostream>
#include <string>

#include "client/lib/client.h"

int main(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: consumer HOST:PORT CELL_ID\n";
    return 2;
  }
  handclasp::client::ConnectionOptions options;
  options.target = argv[1];
  options.actor = "package-test-consumer";
  if (const char* token = std::getenv("HANDCLASP_TOKEN")) options.token = token;
  handclasp::client::Client client(options);

  handclasp::v1::Cell cell;
  cell.set_display_name("package test");
  cell.mutable_robot1()->set_mount("floor");
  cell.mutable_robot2()->set_mount("wall");
  auto created = client.CreateCell(argv[2], cell);
  if (!created.ok()) {
    std::cerr << "CreateCell: " << created.status().ToString() << "\n";
    return 1;
  }
  auto read = client.GetCell(created->name());
  if (!read.ok()) {
    std::cerr << "GetCell: " << read.status().ToString() << "\n";
    return 1;
  }
  if (read->robot1().mount() != "floor" || read->robot2().mount() != "wall") {
    std::cerr << "GetCell: mounts " << read->robot1().mount() << ":" << read->robot2().mount()
              << ", expected floor:wall\n";
    return 1;
  }
  std::cout << "consumer: created and read back " << read->name() << " (" << read->robot1().mount()
            << ":" << read->robot2().mount() << ")\n";
  return 0;
}
