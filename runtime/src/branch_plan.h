// Whether the two image branches of a model may run side by side, one per thread.
//
// The branches: the DarknetImg ops and the DarknetSeg ops, each followed by the ops that read
// only its tensors (its SimpleFusion), up to the first op that belongs to neither (the same rule
// as the converter's planner, converter/arena_planner.h). The converter plans the arena so that
// they can run side by side (every buffer one branch touches is disjoint from every buffer the
// other touches), but the runtime does not take that on trust: a file is untrusted input, and a
// sequential plan (osmi-convert --sequential-plan, or an older file) lets the branches share
// bytes. So the plan is checked here, from the file alone:
//   * every op from the first DarkNet op to the end of the region is in one branch, and no
//     DarkNet op comes after the region;
//   * no arena tensor written by one branch (outputs, scratch) is read or written by the other;
//   * no byte of an arena tensor one branch touches lies in an arena tensor the other touches,
//     and tensors both only read meet no byte either branch touches.
// Anything else runs sequentially, which is always correct.
#pragma once
#include <vector>

#include "osmi/model.h"

namespace osmi::detail {

struct BranchPlan {
  bool ok = false;
  int first = 0, last = 0;   // the region: op indices [first, last]
  std::vector<int> ops[2];   // each branch's ops, in file order (their union is the region)
};

BranchPlan find_concurrent_branches(const Model& model);

}  // namespace osmi::detail
