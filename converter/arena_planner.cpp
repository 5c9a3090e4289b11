#include "arena_planner.h"

#include <algorithm>
#include <numeric>
#include <string>

namespace osmi::convert {
namespace {

uint64_t align(uint64_t v, uint64_t a) { return (v + a - 1) / a * a; }

}  // namespace

ArenaPlan plan_arena(const std::vector<Lifetime>& buffers, uint64_t alignment) {
  ArenaPlan plan;
  plan.alignment = alignment;
  plan.offsets.assign(buffers.size(), 0);
  std::vector<size_t> order(buffers.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    if (buffers[a].bytes != buffers[b].bytes) return buffers[a].bytes > buffers[b].bytes;
    return buffers[a].first < buffers[b].first;
  });
  std::vector<size_t> placed;
  std::vector<std::pair<uint64_t, uint64_t>> busy;  // [begin, end) of conflicting buffers
  for (size_t i : order) {
    const uint64_t size = align(buffers[i].bytes, alignment);
    busy.clear();
    for (size_t j : placed)
      if (buffers_conflict(buffers[i], buffers[j]))
        busy.push_back({plan.offsets[j], plan.offsets[j] + align(buffers[j].bytes, alignment)});
    std::sort(busy.begin(), busy.end());
    // Lowest gap that fits: walk the conflicting ranges in offset order.
    uint64_t offset = 0;
    for (const auto& [begin, end] : busy) {
      if (begin >= offset + size) break;
      offset = std::max(offset, end);
    }
    plan.offsets[i] = offset;
    if (size > 0) placed.push_back(i);
    plan.arena_bytes = std::max(plan.arena_bytes, offset + size);
  }
  plan.lower_bound_bytes = arena_lower_bound(buffers, alignment);
  return plan;
}

Status check_plan(const std::vector<Lifetime>& buffers, const ArenaPlan& plan) {
  auto bad = [](std::string m) { return Status(StatusCode::kInternal, "arena plan: " + m); };
  if (plan.offsets.size() != buffers.size()) return bad("offset count differs from buffer count");
  if (plan.alignment == 0) return bad("alignment is 0");
  for (size_t i = 0; i < buffers.size(); ++i) {
    if (plan.offsets[i] % plan.alignment != 0)
      return bad("buffer " + std::to_string(i) + " offset " + std::to_string(plan.offsets[i]) +
                 " is not a multiple of " + std::to_string(plan.alignment));
    if (plan.offsets[i] + buffers[i].bytes > plan.arena_bytes)
      return bad("buffer " + std::to_string(i) + " ends past the arena");
  }
  for (size_t i = 0; i < buffers.size(); ++i) {
    for (size_t j = i + 1; j < buffers.size(); ++j) {
      if (!buffers_conflict(buffers[i], buffers[j])) continue;
      const uint64_t ai = plan.offsets[i], bi = ai + buffers[i].bytes;
      const uint64_t aj = plan.offsets[j], bj = aj + buffers[j].bytes;
      if (ai < bj && aj < bi)
        return bad("buffers " + std::to_string(i) + " and " + std::to_string(j) +
                   " are live together and overlap in bytes");
    }
  }
  return Status::Ok();
}

uint64_t arena_lower_bound(const std::vector<Lifetime>& buffers, uint64_t alignment) {
  int last_op = -1;
  for (const Lifetime& b : buffers) last_op = std::max(last_op, b.last);
  if (last_op < 0) return 0;
  // Sweep: +size at first, -size after last.
  std::vector<int64_t> delta(static_cast<size_t>(last_op) + 2, 0);
  for (const Lifetime& b : buffers) {
    const int64_t s = static_cast<int64_t>(align(b.bytes, alignment));
    delta[b.first] += s;
    delta[b.last + 1] -= s;
  }
  int64_t live = 0, best = 0;
  for (int t = 0; t <= last_op; ++t) best = std::max(best, live += delta[t]);
  // Concurrent branches: the branch-1 buffers live at op i, the branch-2 buffers live at op j
  // and the others live at both conflict pairwise, so their sum bounds every plan too.
  bool branches = false;
  for (const Lifetime& b : buffers) branches |= b.branch != 0;
  if (branches) {
    const size_t ops = static_cast<size_t>(last_op) + 1;
    std::vector<int64_t> live_in[3];
    for (auto& v : live_in) v.assign(ops, 0);
    for (const Lifetime& b : buffers)
      if (b.branch)
        for (int t = b.first; t <= b.last; ++t) live_in[b.branch][t] += static_cast<int64_t>(align(b.bytes, alignment));
    for (int i = 0; i <= last_op; ++i) {
      if (!live_in[1][i]) continue;
      for (int j = 0; j <= last_op; ++j) {
        if (!live_in[2][j]) continue;
        int64_t sum = live_in[1][i] + live_in[2][j];
        for (const Lifetime& b : buffers)
          if (!b.branch && b.first <= std::min(i, j) && b.last >= std::max(i, j))
            sum += static_cast<int64_t>(align(b.bytes, alignment));
        best = std::max(best, sum);
      }
    }
  }
  return static_cast<uint64_t>(best);
}

GraphLifetimes graph_lifetimes(const graph::Graph& g, bool concurrent_branches) {
  using graph::TensorKind;
  const int n = static_cast<int>(g.tensors.size());
  const int last_op = std::max(0, static_cast<int>(g.ops.size()) - 1);
  std::vector<int> first(n, -1), last(n, -1);
  auto touch = [&](int t, int op) {
    if (first[t] < 0) first[t] = op;
    last[t] = std::max(last[t], op);
  };
  for (int i = 0; i < static_cast<int>(g.ops.size()); ++i) {
    const graph::Op& op = g.ops[i];
    for (int t : op.inputs) touch(t, i);
    for (int t : op.outputs) touch(t, i);
    if (op.scratch >= 0) touch(op.scratch, i);
  }
  // The two DarkNet branches: adjacent op ranges, exchanging no tensor (one may only read what
  // the other reads).
  std::vector<uint8_t> reads(n, 0), writes(n, 0);  // bit b-1: touched by branch b
  int lo[3] = {-1, -1, -1}, hi[3] = {-1, -1, -1}, count[3] = {0, 0, 0};
  for (int i = 0; i < static_cast<int>(g.ops.size()); ++i) {
    const graph::Op& op = g.ops[i];
    const int b = op.stage == graph::Stage::DarknetImg ? 1 : op.stage == graph::Stage::DarknetSeg ? 2 : 0;
    if (!b) continue;
    if (lo[b] < 0) lo[b] = i;
    hi[b] = i;
    ++count[b];
    for (int t : op.inputs) reads[t] |= uint8_t(b);
    for (int t : op.outputs) writes[t] |= uint8_t(b);
    if (op.scratch >= 0) writes[op.scratch] |= uint8_t(b);
  }
  bool branches = concurrent_branches && count[1] > 0 && count[2] > 0 &&
                  count[1] == hi[1] - lo[1] + 1 && count[2] == hi[2] - lo[2] + 1 &&
                  (hi[1] + 1 == lo[2] || hi[2] + 1 == lo[1]);
  // Neither branch may touch what the other writes (nor may both write one tensor).
  for (int t = 0; branches && t < n; ++t)
    if (writes[t] && (((reads[t] | writes[t]) & ~writes[t]) || writes[t] == 3)) branches = false;
  const int region_lo = std::min(lo[1], lo[2]), region_hi = std::max(hi[1], hi[2]);

  GraphLifetimes out;
  out.branches = branches;
  for (int t = 0; t < n; ++t) {
    const graph::Tensor& tensor = g.tensors[t];
    if (tensor.kind == TensorKind::Weight) continue;
    Lifetime l;
    l.bytes = tensor.bytes();
    l.first = first[t] < 0 ? 0 : first[t];
    l.last = last[t] < 0 ? l.first : last[t];
    if (tensor.kind == TensorKind::Input) l.first = 0;     // written by the caller before op 0
    if (tensor.kind == TensorKind::Output) l.last = last_op; // read by the caller after the run
    if (branches) {
      const uint8_t touched = reads[t] | writes[t];
      if (touched == 1 || touched == 2) {
        l.branch = touched;
      } else if (touched == 3) {  // read by both: live whichever branch runs when
        l.first = std::min(l.first, region_lo);
        l.last = std::max(l.last, region_hi);
      }
    }
    out.tensor_ids.push_back(t);
    out.lifetimes.push_back(l);
  }
  return out;
}

}  // namespace osmi::convert
