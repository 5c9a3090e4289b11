#include "branch_plan.h"

#include <algorithm>
#include <cstdint>
#include <utility>
#include <vector>

#include "osmi/osmi_model_generated.h"

namespace osmi::detail {

BranchPlan find_concurrent_branches(const Model& model) {
  BranchPlan none;
  const fb::Model& g = model.graph();
  const auto* ops = g.ops();
  const auto* tensors = g.tensors();
  if (!ops || !tensors) return none;
  const int n_ops = static_cast<int>(ops->size());
  const size_t n_t = tensors->size();

  // Branch of each op (1, 2; 0 = neither) and of each tensor's producer.
  std::vector<int> op_branch(static_cast<size_t>(n_ops), 0), made_by(n_t, 0);
  int first = -1, last = -1;
  for (int i = 0; i < n_ops; ++i) {
    const fb::Op& op = *ops->Get(static_cast<uint32_t>(i));
    int b = op.stage() == fb::Stage::DarknetImg ? 1 : op.stage() == fb::Stage::DarknetSeg ? 2 : 0;
    if (!b && first >= 0 && last == -1 && op.inputs()) {  // inside the region: follow the data
      int from = -1;
      for (int32_t t : *op.inputs()) {
        if (tensors->Get(static_cast<uint32_t>(t))->kind() == fb::TensorKind::Weight) continue;
        const int m = made_by[static_cast<size_t>(t)];
        from = from == -1 ? m : (from == m ? from : 0);
      }
      b = from > 0 ? from : 0;
    }
    if (b && last != -1) return none;  // a branch op after the region ended
    if (b && first < 0) first = i;
    if (!b && first >= 0 && last == -1) last = i - 1;
    op_branch[static_cast<size_t>(i)] = b;
    if (op.outputs())
      for (int32_t t : *op.outputs()) made_by[static_cast<size_t>(t)] = b;
  }
  if (first < 0) return none;
  if (last == -1) last = n_ops - 1;

  std::vector<uint8_t> reads(n_t, 0), writes(n_t, 0);  // bit b-1: touched by branch b
  BranchPlan out;
  for (int i = first; i <= last; ++i) {
    const int b = op_branch[static_cast<size_t>(i)];
    out.ops[b - 1].push_back(i);
    const fb::Op& op = *ops->Get(static_cast<uint32_t>(i));
    const uint8_t bit = uint8_t(b);
    if (op.inputs())
      for (int32_t t : *op.inputs()) reads[static_cast<size_t>(t)] |= bit;
    if (op.outputs())
      for (int32_t t : *op.outputs()) writes[static_cast<size_t>(t)] |= bit;
    if (op.scratch() >= 0) writes[static_cast<size_t>(op.scratch())] |= bit;
  }
  if (out.ops[0].empty() || out.ops[1].empty()) return none;

  // Byte ranges of the arena tensors each branch touches (shared read-only tensors left out:
  // both may read them at once, and neither writes them).
  std::vector<std::pair<uint64_t, uint64_t>> side[2];
  for (size_t t = 0; t < n_t; ++t) {
    const uint8_t touched = reads[t] | writes[t];
    if (!touched) continue;
    const fb::Tensor& x = *tensors->Get(static_cast<uint32_t>(t));
    if (x.kind() == fb::TensorKind::Weight) continue;  // read-only data section
    if (writes[t] && (touched & ~writes[t])) return none;  // one branch writes what the other reads
    if (writes[t] == 3) return none;
    if (touched == 3) continue;
    if (x.size() == 0) continue;
    side[touched == 1 ? 0 : 1].push_back({x.offset(), x.offset() + x.size()});
  }
  // The written tensors of neither side may meet the other side's bytes: sort both, sweep.
  for (auto& s : side) std::sort(s.begin(), s.end());
  size_t j = 0;
  for (const auto& a : side[0]) {
    while (j < side[1].size() && side[1][j].second <= a.first) ++j;
    for (size_t k = j; k < side[1].size() && side[1][k].first < a.second; ++k)
      if (side[1][k].second > a.first) return none;
  }
  // Shared read-only tensors must not meet bytes either side writes.
  for (size_t t = 0; t < n_t; ++t) {
    if ((reads[t] | writes[t]) != 3) continue;
    const fb::Tensor& x = *tensors->Get(static_cast<uint32_t>(t));
    if (x.kind() == fb::TensorKind::Weight || x.size() == 0) continue;
    const uint64_t b0 = x.offset(), b1 = x.offset() + x.size();
    for (const auto& s : side)
      for (const auto& r : s)
        if (r.first < b1 && b0 < r.second) return none;
  }
  out.ok = true;
  out.first = first;
  out.last = last;
  return out;
}

}  // namespace osmi::detail
