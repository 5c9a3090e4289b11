#include "branch_plan.h"

#include <algorithm>
#include <cstdint>
#include <utility>
#include <vector>

#include "osmi/osmi_model_generated.h"

namespace osmi::detail {

BranchRanges find_concurrent_branches(const Model& model) {
  BranchRanges none;
  const fb::Model& g = model.graph();
  const auto* ops = g.ops();
  const auto* tensors = g.tensors();
  if (!ops || !tensors) return none;
  const int n_ops = static_cast<int>(ops->size());
  const size_t n_t = tensors->size();

  int first[2] = {-1, -1}, last[2] = {-1, -1}, count[2] = {0, 0};
  std::vector<uint8_t> reads(n_t, 0), writes(n_t, 0);  // bit b: touched by branch b
  for (int i = 0; i < n_ops; ++i) {
    const fb::Op& op = *ops->Get(i);
    const int b = op.stage() == fb::Stage::DarknetImg ? 0 : op.stage() == fb::Stage::DarknetSeg ? 1 : -1;
    if (b < 0) continue;
    if (first[b] < 0) first[b] = i;
    last[b] = i;
    ++count[b];
    const uint8_t bit = uint8_t(1u << b);
    if (op.inputs())
      for (int32_t t : *op.inputs()) reads[static_cast<size_t>(t)] |= bit;
    if (op.outputs())
      for (int32_t t : *op.outputs()) writes[static_cast<size_t>(t)] |= bit;
    if (op.scratch() >= 0) writes[static_cast<size_t>(op.scratch())] |= bit;
  }
  for (int b = 0; b < 2; ++b)
    if (count[b] == 0 || count[b] != last[b] - first[b] + 1) return none;
  if (last[0] + 1 != first[1] && last[1] + 1 != first[0]) return none;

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
  BranchRanges out;
  out.ok = true;
  for (int b = 0; b < 2; ++b) out.first[b] = first[b], out.last[b] = last[b];
  return out;
}

}  // namespace osmi::detail
