// The input format of fuzz_solve_request, shared with the seed generator
// (make_fuzz_corpus.cc) so that both agree on it:
//   byte 0     bits 0-3: index into kMounts (modulo kMountCount), the
//              installation of the session the requests go to; bit 4
//              (kKeepNames): keep the requests' own resource names
//   bytes 1-2  n, little endian: length of the AddPointsRequest
//   n bytes    handclasp.v1.AddPointsRequest, protobuf wire format
//   the rest   handclasp.v1.SolveSessionRequest, protobuf wire format
#pragma once

#include <cstdint>
#include <string>

#include "handclasp/v1/handclasp.pb.h"

namespace handclasp::fuzz {

// robot1_mount, robot2_mount of the session: every family and its corner
// cases: tilt 0 and 180 (1-DOF), known tilts 90, 30 and nearly 0 and 180
// (2-DOF), and SO(3) (unknown, wall/wall, two tilted robots).
inline constexpr const char* kMounts[][2] = {
    {"floor", "floor"},          {"floor", "ceiling"},       {"floor", "wall"},
    {"wall", "ceiling"},         {"tilted:30", "floor"},     {"tilted:0.001", "floor"},
    {"tilted:179.999", "floor"}, {"unknown", "unknown"},     {"wall", "wall"},
    {"ceiling", "ceiling"},      {"tilted:45", "tilted:45"},
};
inline constexpr int kMountCount = sizeof(kMounts) / sizeof(kMounts[0]);
inline constexpr uint8_t kKeepNames = 0x10;

inline std::string EncodeSolveInput(uint8_t flags, const v1::AddPointsRequest& add,
                                    const v1::SolveSessionRequest& solve) {
  const std::string add_bytes = add.SerializeAsString();
  std::string out;
  out += static_cast<char>(flags);
  out += static_cast<char>(add_bytes.size() & 0xFF);
  out += static_cast<char>((add_bytes.size() >> 8) & 0xFF);
  return out + add_bytes + solve.SerializeAsString();
}

}  // namespace handclasp::fuzz
