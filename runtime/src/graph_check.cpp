// Semantic checks of a verified model FlatBuffer: everything a Session will later trust.
#include <cstdint>
#include <algorithm>
#include <string>
#include <unordered_set>
#include <vector>

#include "model_checks.h"

namespace osmi::detail {
namespace {

Status invalid(std::string msg) { return Status(StatusCode::kInvalidModel, std::move(msg)); }

// Kernels index with int, so every dim and element count must fit one.
constexpr int64_t kMaxElements = int64_t{1} << 31;
constexpr uint64_t kMinArenaAlignment = 8;  // Sinkhorn scratch holds doubles
constexpr uint64_t kMaxArenaAlignment = 4096;

std::string tname(const fb::Tensor& t) { return "'" + t.name()->str() + "'"; }
std::vector<int64_t> shape_of(const fb::Tensor& t) {
  return std::vector<int64_t>(t.shape()->begin(), t.shape()->end());
}

bool is_arena(fb::TensorKind k) { return k != fb::TensorKind::Weight; }

Status check_tensor(const fb::Tensor& t, uint64_t data_size, const fb::MemoryPlan& plan) {
  const std::string n = "tensor " + tname(t);
  const size_t esize = dtype_size(t.dtype());
  if (esize == 0) return invalid(n + " has unknown dtype " + std::to_string(int(t.dtype())));
  if (t.kind() < fb::TensorKind::MIN || t.kind() > fb::TensorKind::MAX) {
    return invalid(n + " has unknown kind " + std::to_string(int(t.kind())));
  }
  if (t.dtype() != fb::DType::F32) {
    return invalid(n + " has dtype " + fb::EnumNameDType(t.dtype()) +
                   "; this runtime's kernels take F32 only");
  }
  if (!t.shape() || t.shape()->size() == 0) return invalid(n + " has no shape");
  int64_t elements = 1;
  for (int64_t d : *t.shape()) {
    if (d <= 0) return invalid(n + " has non-positive dimension " + std::to_string(d));
    if (__builtin_mul_overflow(elements, d, &elements) || elements > kMaxElements) {
      return invalid(n + " has more than 2^31 elements");
    }
  }
  uint64_t bytes = static_cast<uint64_t>(elements) * esize;  // < 2^34, no overflow
  if (t.kind() == fb::TensorKind::Weight && t.packing() != format::kPackingRowMajor) {
    if (t.packing() != format::kPackingGemmPanel16 && t.packing() != format::kPackingConvRowTile12 &&
        !format::is_winograd_packing(t.packing())) {
      return invalid(n + " uses weight packing " + std::to_string(t.packing()) +
                     ", which this runtime does not support");
    }
    if (!packed_weight_bytes(t.packing(), shape_of(t), &bytes)) {
      return invalid(n + " has packing " + std::to_string(t.packing()) + " (" +
                     packing_name(t.packing()) + "), which needs a shape of rank " +
                     (t.packing() == format::kPackingConvRowTile12   ? "4"
                      : t.packing() == format::kPackingWinogradF2x3   ? "4 ending 4x4"
                      : t.packing() == format::kPackingWinogradF2x3S2 ? "4 ending 5x5"
                      : t.packing() == format::kPackingWinogradF4x3   ? "4 ending 6x6"
                                                                     : ">= 2") +
                     " and a packed size below 2^62 bytes; its shape is " +
                     shape_text(shape_of(t)));
    }
  }
  if (t.size() != bytes) {
    return invalid(n + " has size " + std::to_string(t.size()) + " bytes, but its shape" +
                   (t.kind() == fb::TensorKind::Weight && t.packing() != 0
                        ? std::string(" in packing ") + packing_name(t.packing())
                        : std::string()) +
                   " needs " + std::to_string(bytes));
  }
  uint64_t end = 0;
  const bool end_ok = !__builtin_add_overflow(t.offset(), t.size(), &end);
  if (t.kind() == fb::TensorKind::Weight) {
    if (t.offset() % format::kDataAlignment != 0) {
      return invalid(n + " offset " + std::to_string(t.offset()) + " is not a multiple of " +
                     std::to_string(format::kDataAlignment));
    }
    if (!end_ok || end > data_size) {
      return invalid(n + " [" + std::to_string(t.offset()) + ", +" + std::to_string(t.size()) +
                     ") runs past the end of the " + std::to_string(data_size) +
                     "-byte data section");
    }
    return Status::Ok();
  }
  if (t.packing() != 0) return invalid(n + " is an arena tensor with a weight packing id");
  if (t.offset() % plan.alignment() != 0) {
    return invalid(n + " arena offset " + std::to_string(t.offset()) +
                   " is not a multiple of the plan alignment " + std::to_string(plan.alignment()));
  }
  if (!end_ok || end > plan.arena_bytes()) {
    return invalid(n + " [" + std::to_string(t.offset()) + ", +" + std::to_string(t.size()) +
                   ") runs past the " + std::to_string(plan.arena_bytes()) + "-byte arena");
  }
  return Status::Ok();
}

// Model inputs/outputs: the listed indices are exactly the tensors of that kind, each once.
Status check_io_list(const fb::Model& m, const flatbuffers::Vector<int32_t>* list,
                     fb::TensorKind kind, const char* what) {
  const auto& tensors = *m.tensors();
  std::vector<bool> listed(tensors.size(), false);
  if (list) {
    for (int32_t idx : *list) {
      if (idx < 0 || static_cast<uint32_t>(idx) >= tensors.size()) {
        return invalid(std::string("model ") + what + " index " + std::to_string(idx) +
                       " is out of range (" + std::to_string(tensors.size()) + " tensors)");
      }
      const fb::Tensor& t = *tensors.Get(idx);
      if (t.kind() != kind) {
        return invalid(std::string("model ") + what + " " + tname(t) + " has kind " +
                       fb::EnumNameTensorKind(t.kind()) + ", expected " +
                       fb::EnumNameTensorKind(kind));
      }
      if (listed[idx]) return invalid(std::string("model ") + what + " " + tname(t) + " is listed twice");
      listed[idx] = true;
    }
  }
  for (uint32_t i = 0; i < tensors.size(); ++i) {
    if (tensors.Get(i)->kind() == kind && !listed[i]) {
      return invalid("tensor " + tname(*tensors.Get(i)) + " has kind " +
                     fb::EnumNameTensorKind(kind) + " but is not in the model's " + what);
    }
  }
  return Status::Ok();
}

// Lifetime of an arena tensor in op positions: [first, last], inclusive. Inputs are written
// before op 0 (first = -1); model outputs are read after the last op (last = ops).
struct Lifetime {
  int first = kUndefined;
  int last = kUndefined;
  static constexpr int kUndefined = -2;
  bool defined() const { return first != kUndefined; }
};

Status check_dataflow(const fb::Model& m, std::vector<Lifetime>* life) {
  const auto& tensors = *m.tensors();
  const int n_ops = m.ops() ? static_cast<int>(m.ops()->size()) : 0;
  life->assign(tensors.size(), Lifetime{});
  for (uint32_t i = 0; i < tensors.size(); ++i) {
    if (tensors.Get(i)->kind() == fb::TensorKind::Input) (*life)[i] = {-1, -1};
  }
  for (int k = 0; k < n_ops; ++k) {
    const fb::Op& op = *m.ops()->Get(k);
    if (op.inputs()) {
      for (int32_t idx : *op.inputs()) {
        const fb::Tensor& t = *tensors.Get(idx);
        if (t.kind() == fb::TensorKind::Weight) continue;  // constants are always defined
        Lifetime& l = (*life)[idx];
        if (!l.defined()) {
          return invalid(op_label(m, k) + " reads tensor " + tname(t) +
                         " before any op writes it");
        }
        l.last = k;
      }
    }
    for (int32_t idx : *op.outputs()) {  // check_op guaranteed the vector exists
      Lifetime& l = (*life)[idx];
      if (l.defined()) {
        return invalid(op_label(m, k) + " writes tensor " + tname(*tensors.Get(idx)) +
                       ", which is already written " +
                       (l.first < 0 ? std::string("as a model input") : "by op " + std::to_string(l.first)));
      }
      l = {k, k};
    }
    if (op.scratch() >= 0) {
      Lifetime& l = (*life)[op.scratch()];
      if (l.defined()) {
        return invalid(op_label(m, k) + " uses scratch tensor " +
                       tname(*tensors.Get(op.scratch())) + ", already used by op " +
                       std::to_string(l.first));
      }
      l = {k, k};
    }
  }
  if (m.outputs()) {
    for (int32_t idx : *m.outputs()) {
      Lifetime& l = (*life)[idx];
      if (!l.defined()) {
        return invalid("model output " + tname(*tensors.Get(idx)) + " is never written by any op");
      }
      l.last = n_ops;
    }
  }
  return Status::Ok();
}

// Two arena tensors that are live at the same op must not share a byte. Sorted by offset, each
// tensor is compared only with those starting inside it, so this is O(n log n + overlaps).
Status check_plan_overlaps(const fb::Model& m, const std::vector<Lifetime>& life) {
  const auto& tensors = *m.tensors();
  std::vector<uint32_t> order;
  for (uint32_t i = 0; i < tensors.size(); ++i) {
    if (is_arena(tensors.Get(i)->kind()) && life[i].defined()) order.push_back(i);
  }
  std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) {
    return tensors.Get(a)->offset() < tensors.Get(b)->offset();
  });
  for (size_t i = 0; i < order.size(); ++i) {
    const fb::Tensor& a = *tensors.Get(order[i]);
    const uint64_t a_end = a.offset() + a.size();  // checked against arena_bytes before
    for (size_t j = i + 1; j < order.size(); ++j) {
      const fb::Tensor& b = *tensors.Get(order[j]);
      if (b.offset() >= a_end) break;
      const Lifetime& la = life[order[i]];
      const Lifetime& lb = life[order[j]];
      if (la.first <= lb.last && lb.first <= la.last) {
        return invalid("memory plan: tensors " + tname(a) + " [" + std::to_string(a.offset()) +
                       ", +" + std::to_string(a.size()) + ") and " + tname(b) + " [" +
                       std::to_string(b.offset()) + ", +" + std::to_string(b.size()) +
                       ") overlap in the arena while both are live (ops " +
                       std::to_string(la.first) + ".." + std::to_string(la.last) + " and " +
                       std::to_string(lb.first) + ".." + std::to_string(lb.last) + ")");
      }
    }
  }
  return Status::Ok();
}

}  // namespace

const char* packing_name(uint32_t packing) {
  switch (packing) {
    case format::kPackingRowMajor: return "RowMajor";
    case format::kPackingGemmPanel16: return "GemmPanel16";
    case format::kPackingConvRowTile12: return "ConvRowTile12";
    case format::kPackingWinogradF2x3: return "WinogradF2x3";
    case format::kPackingWinogradF2x3S2: return "WinogradF2x3S2";
    case format::kPackingWinogradF4x3: return "WinogradF4x3";
    default: return "unknown";
  }
}

bool packed_weight_bytes(uint32_t packing, const std::vector<int64_t>& shape, uint64_t* bytes) {
  uint64_t tile = 0;
  if (packing == format::kPackingGemmPanel16 && shape.size() >= 2) tile = 16;
  if (packing == format::kPackingConvRowTile12 && shape.size() == 4) tile = 12;
  // Winograd U: planes of 12-channel tiles, the same count as 12-row tiles of Cin·side².
  const int side = format::winograd_packing_patch(packing);
  if (side && shape.size() == 4 && shape[2] == side && shape[3] == side) tile = 12;
  if (packing == format::kPackingRowMajor) tile = 1;
  if (tile == 0 || shape.empty()) return false;
  uint64_t per_row = 1;
  for (size_t d = 1; d < shape.size(); ++d) {
    if (shape[d] <= 0 || __builtin_mul_overflow(per_row, static_cast<uint64_t>(shape[d]), &per_row))
      return false;
  }
  if (shape[0] <= 0) return false;
  const uint64_t rows = static_cast<uint64_t>(shape[0]);
  uint64_t padded = 0, v = 0;
  if (__builtin_add_overflow(rows, tile - 1, &padded)) return false;
  padded = padded / tile * tile;
  if (__builtin_mul_overflow(padded, per_row, &v) || __builtin_mul_overflow(v, uint64_t{4}, &v) ||
      v >= (uint64_t{1} << 62))
    return false;
  *bytes = v;
  return true;
}

Status check_graph(const fb::Model& m, uint64_t data_size) {
  const fb::MemoryPlan* plan = m.plan();
  if (!plan) return invalid("model has no memory plan");
  const uint64_t a = plan->alignment();
  if (a < kMinArenaAlignment || a > kMaxArenaAlignment || (a & (a - 1)) != 0) {
    return invalid("memory plan alignment " + std::to_string(a) +
                   " is not a power of two in [8, 4096]");
  }
  if (plan->arena_bytes() > (uint64_t{1} << 48)) {
    return invalid("memory plan arena_bytes " + std::to_string(plan->arena_bytes()) +
                   " is implausibly large");
  }
  // On 32-bit targets size_t is narrower than the file's u64: a plan that does not fit (with the
  // over-read pad and alignment) would be truncated into a tiny arena and overrun at run time.
  if (plan->arena_bytes() > uint64_t(SIZE_MAX / 2)) {
    return invalid("memory plan arena_bytes " + std::to_string(plan->arena_bytes()) +
                   " does not fit this platform's address space");
  }
  if (!m.tensors()) return invalid("model has no tensor table");
  const auto& tensors = *m.tensors();
  std::unordered_set<std::string_view> names;
  for (const fb::Tensor* t : tensors) {
    Status s = check_tensor(*t, data_size, *plan);
    if (!s.ok()) return s;
    if (!names.insert(t->name()->string_view()).second) {
      return invalid("duplicate tensor name " + tname(*t));
    }
  }
  Status s = check_io_list(m, m.inputs(), fb::TensorKind::Input, "inputs");
  if (!s.ok()) return s;
  s = check_io_list(m, m.outputs(), fb::TensorKind::Output, "outputs");
  if (!s.ok()) return s;
  if (!m.outputs() || m.outputs()->size() == 0) return invalid("model has no outputs");
  if (m.ops()) {
    for (uint32_t k = 0; k < m.ops()->size(); ++k) {
      s = check_op(m, static_cast<int>(k));
      if (!s.ok()) return s;
    }
  }
  std::vector<Lifetime> life;
  s = check_dataflow(m, &life);
  if (!s.ok()) return s;
  return check_plan_overlaps(m, life);
}

}  // namespace osmi::detail
