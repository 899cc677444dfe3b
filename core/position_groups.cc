#include "core/position_groups.h"

#include <array>
#include <cmath>
#include <cstdint>
#include <initializer_list>
#include <vector>

namespace handclasp {
namespace {

// Cell indices fit 32 bits: |coordinate| <= 1e5 mm and cells >= 2e-3 mm.
using Cell = std::array<std::int32_t, 3>;

// splitmix64's finaliser: cell indices are small consecutive integers.
std::uint64_t Mix(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// One Mix per cell: the three indices combined with odd constants first.
std::uint64_t HashCells(std::uint64_t seed, std::initializer_list<const Cell*> cells) {
  std::uint64_t h = seed;
  for (const Cell* c : cells) {
    const auto u = [c](int k) {
      return static_cast<std::uint64_t>(static_cast<std::uint32_t>((*c)[k]));
    };
    h = Mix(h ^ (u(0) * 0x9e3779b97f4a7c15ULL + u(1) * 0xc2b2ae3d27d4eb4fULL +
                 u(2) * 0x165667b19e3779f9ULL));
  }
  return h;
}

// The leader lists by (robot-1 cell, robot-2 cell): a flat hash table of list
// heads, open addressing with linear probing, sized once (never more than
// half full), 8 bytes a slot so that it stays in cache as far as it can (a
// node-based std::unordered_map made grouping 100,000 points take most of a
// second). A slot is named by the key's hash, not the key: two cells whose
// 64-bit hashes agree share a list, which costs a distance check, never a
// wrong answer (every leader on a list is checked against the point).
class LeaderTable {
 public:
  explicit LeaderTable(size_t max_entries) {
    size_t capacity = 16;
    while (capacity < 2 * max_entries) capacity *= 2;
    mask_ = capacity - 1;
    slots_.assign(capacity, Slot{});
  }

  // The first leader of the list, or -1.
  int Head(std::uint64_t hash) const {
    const std::uint32_t tag = Tag(hash);
    for (size_t i = hash & mask_;; i = (i + 1) & mask_) {
      if (!slots_[i].used) return -1;
      if (slots_[i].tag == tag) return slots_[i].head;
    }
  }

  // The head of the list, to prepend to (-1 for a new list).
  int& HeadSlot(std::uint64_t hash) {
    const std::uint32_t tag = Tag(hash);
    size_t i = hash & mask_;
    for (; slots_[i].used; i = (i + 1) & mask_) {
      if (slots_[i].tag == tag) return slots_[i].head;
    }
    slots_[i].used = true;
    slots_[i].tag = tag;
    return slots_[i].head;
  }

 private:
  struct Slot {
    std::int32_t head = -1;
    std::uint32_t tag : 31;
    std::uint32_t used : 1;
    Slot() : tag(0), used(0) {}
  };
  // The hash's high bits (the slot index uses the low ones).
  static std::uint32_t Tag(std::uint64_t hash) { return static_cast<std::uint32_t>(hash >> 33); }
  size_t mask_ = 0;
  std::vector<Slot> slots_;
};

// One bit per hashed robot-1 cell that holds a leader: most points have no
// leader near them, and this says so from 4 bytes per point (in cache)
// instead of a probe into the table (a cache miss each). A set bit may be
// another cell's (then the table says no); a clear one is exact.
class CellFilter {
 public:
  explicit CellFilter(size_t max_entries) {
    while ((size_t{1} << bits_log2_) < 32 * max_entries) ++bits_log2_;
    words_.assign(((size_t{1} << bits_log2_) + 63) / 64, 0);
  }
  void Add(const Cell& c) {
    const size_t bit = Bit(c);
    words_[bit >> 6] |= std::uint64_t{1} << (bit & 63);
  }
  bool MayHold(const Cell& c) const {
    const size_t bit = Bit(c);
    return ((words_[bit >> 6] >> (bit & 63)) & 1) != 0;
  }

 private:
  // Multiplicative (Fibonacci) hashing: the top bits of a product with odd
  // constants spread neighbouring cells well enough for a filter, at a
  // fraction of HashCells' cost (pass 2 hashes 8 cells a point).
  size_t Bit(const Cell& c) const {
    const auto u = [&c](int k) {
      return static_cast<std::uint64_t>(static_cast<std::uint32_t>(c[k]));
    };
    const std::uint64_t h = (u(0) * 0x9e3779b97f4a7c15ULL) ^ (u(1) * 0xc2b2ae3d27d4eb4fULL) ^
                            (u(2) * 0x165667b19e3779f9ULL);
    return static_cast<size_t>((h * 0xd6e8feb86659fd93ULL) >> (64 - bits_log2_));
  }
  int bits_log2_ = 16;
  std::vector<std::uint64_t> words_;
};

// The cells along one axis that the interval [x - tol, x + tol] touches.
// The interval is widened by 1e-6 tol so that rounding in the subtraction or
// the division can never leave out a cell of a point within tol (both are
// monotone, and 1e-6 tol is far above one rounding of a 100 m coordinate).
void Span(double x, double tol_mm, double cell_mm, std::int32_t* lo, std::int32_t* hi) {
  const double widened = tol_mm * (1 + 1e-6);
  *lo = static_cast<std::int32_t>(std::floor((x - widened) / cell_mm));
  *hi = static_cast<std::int32_t>(std::floor((x + widened) / cell_mm));
}

Cell CellOf(const Eigen::Vector3d& p, double cell_mm) {
  return {static_cast<std::int32_t>(std::floor(p.x() / cell_mm)),
          static_cast<std::int32_t>(std::floor(p.y() / cell_mm)),
          static_cast<std::int32_t>(std::floor(p.z() / cell_mm))};
}

// Calls f(cell) for every cell of the box [lo, hi].
template <typename F>
void ForEachCell(const Cell& lo, const Cell& hi, F&& f) {
  for (std::int32_t x = lo[0]; x <= hi[0]; ++x) {
    for (std::int32_t y = lo[1]; y <= hi[1]; ++y) {
      for (std::int32_t z = lo[2]; z <= hi[2]; ++z) f(Cell{x, y, z});
    }
  }
}

}  // namespace

StatusOr<PositionGroups> GroupPositions(const PointPairs& points, double tol_mm, StopPoller& stop) {
  const double cell_mm = 2 * tol_mm;
  const int n = static_cast<int>(points.size());
  PositionGroups out;
  out.leader.assign(n, -1);
  // Most sets repeat few positions. A point with no other point within
  // tol_mm in robot 1's frame is a group of its own that absorbs nothing, so
  // two passes over bitmaps of robot-1 cells (which fit in cache) set those
  // aside, and only the rest (the candidates) go through the leader table.
  // Pass 1: the cells holding a point, and those holding two or more.
  CellFilter once(points.size()), twice(points.size());
  for (int j = 0; j < n; ++j) {
    if (Status s = stop.Tick(); !s.ok()) return s;
    const Cell c = CellOf(points[j].b1_p_mm, cell_mm);
    if (once.MayHold(c)) twice.Add(c);
    once.Add(c);
  }
  // Pass 2: a candidate has another point in its own cell or any point in
  // another cell its tol_mm box touches (a filter's false positives only add
  // candidates).
  std::vector<int> candidates;
  for (int j = 0; j < n; ++j) {
    if (Status s = stop.Tick(); !s.ok()) return s;
    const Eigen::Vector3d& b1 = points[j].b1_p_mm;
    const Cell own = CellOf(b1, cell_mm);
    Cell lo, hi;
    for (int k = 0; k < 3; ++k) Span(b1[k], tol_mm, cell_mm, &lo[k], &hi[k]);
    bool near = twice.MayHold(own);
    ForEachCell(lo, hi, [&](const Cell& c) { near = near || (c != own && once.MayHold(c)); });
    if (near) {
      candidates.push_back(j);
    } else {
      out.leader[j] = j;
      ++out.groups;
    }
  }

  // Pass 3, the candidates in input order: leaders by (robot-1 cell, robot-2
  // cell), as singly linked lists (of candidate ranks) through next_leader,
  // and a filter of the robot-1 cells holding a leader, so that a point far
  // from every leader costs 8 bit tests and no table probe.
  LeaderTable head(candidates.size());
  CellFilter occupied(candidates.size());
  std::vector<int> next_leader(candidates.size(), -1);
  for (size_t rank = 0; rank < candidates.size(); ++rank) {
    const int j = candidates[rank];
    if (Status s = stop.Tick(); !s.ok()) return s;
    const PointPair& p = points[j];
    Cell lo1, hi1, lo2, hi2;
    for (int k = 0; k < 3; ++k) {
      Span(p.b1_p_mm[k], tol_mm, cell_mm, &lo1[k], &hi1[k]);
      Span(p.b2_p_mm[k], tol_mm, cell_mm, &lo2[k], &hi2[k]);
    }
    int best = -1;
    ForEachCell(lo1, hi1, [&](const Cell& c1) {
      if (!occupied.MayHold(c1)) return;
      ForEachCell(lo2, hi2, [&](const Cell& c2) {
        for (int r = head.Head(HashCells(0, {&c1, &c2})); r >= 0; r = next_leader[r]) {
          const int l = candidates[r];
          if ((best < 0 || l < best) && (points[l].b1_p_mm - p.b1_p_mm).norm() < tol_mm &&
              (points[l].b2_p_mm - p.b2_p_mm).norm() < tol_mm) {
            best = l;
          }
        }
      });
    });
    if (best >= 0) {
      out.leader[j] = best;
      continue;
    }
    out.leader[j] = j;
    ++out.groups;
    const Cell c1 = CellOf(p.b1_p_mm, cell_mm);
    occupied.Add(c1);
    const Cell c2 = CellOf(p.b2_p_mm, cell_mm);
    int& first = head.HeadSlot(HashCells(0, {&c1, &c2}));
    next_leader[rank] = first;  // -1 for a new cell
    first = static_cast<int>(rank);
  }
  return out;
}

}  // namespace handclasp
