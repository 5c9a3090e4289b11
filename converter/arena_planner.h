// Activation memory plan (TFLite ArenaPlanner style): one arena, every arena tensor at a fixed
// offset, two tensors sharing bytes only when their lifetimes are disjoint.
#pragma once
#include <cstdint>
#include <vector>

#include "graph/ir.h"
#include "osmi/status.h"

namespace osmi::convert {

// A buffer live over op indices [first, last] inclusive. `branch` 1 or 2: touched by the ops of
// one of two concurrent branches (the two DarkNets, which the runtime may run side by side on
// two threads); a branch-1 buffer conflicts with every branch-2 buffer whatever the indices.
struct Lifetime {
  uint64_t bytes = 0;
  int first = 0;
  int last = 0;
  int branch = 0;
};

// Whether two buffers may never share bytes.
inline bool buffers_conflict(const Lifetime& a, const Lifetime& b) {
  if (a.branch && b.branch && a.branch != b.branch) return true;
  return a.first <= b.last && b.first <= a.last;
}

struct ArenaPlan {
  std::vector<uint64_t> offsets;    // one per Lifetime, multiples of `alignment`
  uint64_t arena_bytes = 0;         // max(offset + aligned size)
  uint64_t lower_bound_bytes = 0;   // max over ops of live aligned bytes
  uint64_t alignment = 64;
};

// Greedy by size: largest first (ties: earlier first use, then index), each at the lowest
// `alignment`-multiple offset that does not overlap an already placed, lifetime-overlapping one.
ArenaPlan plan_arena(const std::vector<Lifetime>& buffers, uint64_t alignment);

// Independent check: alignment, and no two lifetime-overlapping buffers share a byte; the arena
// size covers every buffer. The message names the first offending pair.
Status check_plan(const std::vector<Lifetime>& buffers, const ArenaPlan& plan);

// max over op indices of the sum of aligned sizes of the buffers live there: no plan can be
// smaller.
uint64_t arena_lower_bound(const std::vector<Lifetime>& buffers, uint64_t alignment);

// Arena tensors of a graph (every kind but Weight) and their lifetimes: inputs live from op 0,
// outputs to the last op, scratch only within its op, activations from producer to last reader.
// With `concurrent_branches`, and if the DarkNetImg and DarkNetSeg ops are two adjacent op
// ranges that exchange no tensor, each tensor touched by one branch only gets that branch, and
// a tensor both read (an input of both) lives over both ranges; `branches` reports whether that
// applied (otherwise the plan is the sequential one).
struct GraphLifetimes {
  std::vector<int> tensor_ids;
  std::vector<Lifetime> lifetimes;
  bool branches = false;
};
GraphLifetimes graph_lifetimes(const graph::Graph& g, bool concurrent_branches = true);

}  // namespace osmi::convert
