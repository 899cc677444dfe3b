#include "client/cli/commands.h"

#include <iostream>

namespace handclasp::cli {

void PrintError(const std::string& message) {
  std::cerr << "handclasp: error: " << message << "\n";
}

}  // namespace handclasp::cli
