// Replays inputs through a fuzz target without libFuzzer, so that the gcc
// build runs the seed corpus and the regression inputs as ordinary tests.
//
//   fuzz_<target>_replay PATH...   every regular file below each PATH (a
//                                  folder, recursively, or a single file)
//
// Exit 0 when every input ran; 1 on a bad or empty PATH (a test that replays
// nothing must not pass). A finding aborts the process, as under libFuzzer.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

namespace fs = std::filesystem;

// README.md and the like document a folder; they are not inputs.
bool IsInput(const fs::path& path) { return path.extension() != ".md"; }

std::vector<fs::path> InputsBelow(const fs::path& root) {
  std::vector<fs::path> files;
  if (fs::is_regular_file(root)) {
    files.push_back(root);
  } else if (fs::is_directory(root)) {
    for (const auto& entry : fs::recursive_directory_iterator(root)) {
      if (entry.is_regular_file() && IsInput(entry.path())) files.push_back(entry.path());
    }
  }
  // Directory order is unspecified; a fixed order makes a failure repeatable.
  std::sort(files.begin(), files.end());
  return files;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s PATH...  (files or folders of inputs)\n", argv[0]);
    return 1;
  }
  size_t total = 0;
  for (int i = 1; i < argc; ++i) {
    const std::vector<fs::path> files = InputsBelow(argv[i]);
    if (files.empty()) {
      std::fprintf(stderr, "%s: no inputs in %s\n", argv[0], argv[i]);
      return 1;
    }
    for (const fs::path& file : files) {
      std::ifstream in(file, std::ios::binary);
      if (!in) {
        std::fprintf(stderr, "%s: cannot read %s\n", argv[0], file.c_str());
        return 1;
      }
      const std::vector<char> bytes((std::istreambuf_iterator<char>(in)),
                                    std::istreambuf_iterator<char>());
      // Named before the run, so that the log shows which input aborted.
      std::fprintf(stderr, "replay %s (%zu bytes)\n", file.c_str(), bytes.size());
      LLVMFuzzerTestOneInput(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
      ++total;
    }
  }
  std::fprintf(stderr, "%s: %zu inputs replayed, no finding\n", argv[0], total);
  return 0;
}
