// Whether the two DarkNet branches of a model may run side by side, one per thread.
//
// The converter plans the arena so that they can (arena_planner.h: every buffer one branch
// touches is disjoint from every buffer the other touches), but the runtime does not take that
// on trust: a file is untrusted input, and a sequential plan (osmi-convert --sequential-plan, or
// an older file) lets the branches share bytes. So the ranges and the plan are checked here,
// from the file alone:
//   * the DarknetImg ops and the DarknetSeg ops are two adjacent, contiguous op ranges;
//   * no arena tensor written by one branch (outputs, scratch) is read or written by the other;
//   * no byte of an arena tensor one branch touches lies in an arena tensor the other touches,
//     except tensors both only read (their bytes are then written by neither).
// Anything else runs sequentially, which is always correct.
#pragma once
#include "osmi/model.h"

namespace osmi::detail {

struct BranchRanges {
  bool ok = false;
  int first[2] = {0, 0};  // op index ranges [first, last] of DarknetImg and DarknetSeg
  int last[2] = {0, 0};
  // The two ranges are adjacent: together they are the ops [region_first(), region_last()].
  int region_first() const { return first[0] < first[1] ? first[0] : first[1]; }
  int region_last() const { return last[0] > last[1] ? last[0] : last[1]; }
};

BranchRanges find_concurrent_branches(const Model& model);

}  // namespace osmi::detail
