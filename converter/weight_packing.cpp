#include "weight_packing.h"

#include <type_traits>
#include <vector>

#include "osmi/format.h"
#include "osmi/kernels/conv.h"
#include "osmi/kernels/conv_winograd.h"
#include "osmi/kernels/gemm.h"

namespace osmi::convert {
namespace {

Status claim(graph::Graph* g, int t, uint32_t packing, std::vector<uint32_t>* want) {
  const uint32_t prev = (*want)[t];
  if (prev != format::kPackingRowMajor && prev != packing)
    return Status(StatusCode::kInternal, "packing: weight '" + g->tensors[t].name +
                                             "' is used in two layouts (" + std::to_string(prev) +
                                             " and " + std::to_string(packing) + ")");
  (*want)[t] = packing;
  return Status::Ok();
}

// Encoder/decoder weight slots (schema order) that are GEMM operands.
std::vector<int> layer_gemm_slots(bool decoder) {
  if (decoder) return {0, 2, 4, 6, 8, 10};
  return {0, 2, 4, 6};
}

}  // namespace

Status pack_weights(graph::Graph* g) {
  std::vector<uint32_t> want(g->tensors.size(), format::kPackingRowMajor);
  for (const graph::Op& op : g->ops) {
    Status s = std::visit(
        [&](const auto& o) -> Status {
          using T = std::decay_t<decltype(o)>;
          if constexpr (std::is_same_v<T, graph::Conv2dOpts>) {
            return claim(g, op.weights[0], format::kPackingConvRowTile12, &want);
          } else if constexpr (std::is_same_v<T, graph::LinearOpts>) {
            return claim(g, op.weights[0], format::kPackingGemmPanel16, &want);
          } else if constexpr (std::is_same_v<T, graph::EncoderLayerOpts> ||
                               std::is_same_v<T, graph::DecoderLayerOpts>) {
            if (o.d_model % kernels::kGemmNr != 0) return Status::Ok();
            for (int slot : layer_gemm_slots(std::is_same_v<T, graph::DecoderLayerOpts>)) {
              Status c = claim(g, op.weights[slot], format::kPackingGemmPanel16, &want);
              if (!c.ok()) return c;
            }
            return Status::Ok();
          } else {
            return Status::Ok();
          }
        },
        op.options);
    if (!s.ok()) return s;
  }
  for (size_t t = 0; t < g->tensors.size(); ++t) {
    graph::Tensor& w = g->tensors[t];
    if (want[t] == format::kPackingRowMajor || w.packing == want[t]) continue;
    if (w.kind != graph::TensorKind::Weight || w.packing != format::kPackingRowMajor)
      return Status(StatusCode::kInternal, "packing: tensor '" + w.name + "' cannot be packed");
    const bool has_data = !w.data.empty();
    if (has_data && static_cast<int64_t>(w.data.size()) != w.numel())
      return Status(StatusCode::kInternal, "packing: weight '" + w.name + "' has no data");
    w.packing = want[t];
    if (!has_data) continue;
    std::vector<float> packed(w.stored_floats());
    const int rows = static_cast<int>(w.shape[0]);
    const int per_row = static_cast<int>(w.numel() / w.shape[0]);
    if (w.packing == format::kPackingGemmPanel16) {
      kernels::pack_weight_nk(rows, per_row, w.data.data(), packed.data());
    } else {
      const int k = static_cast<int>(w.shape[2]);
      // Only cout, cin and k matter for the layout (h, w, stride do not).
      const kernels::Conv2dShape cs{static_cast<int>(w.shape[1]), 1, 1, rows, k, 1};
      kernels::pack_conv_weight(cs, w.data.data(), packed.data());
    }
    w.data = std::move(packed);
  }
  return Status::Ok();
}

kernels::Conv2dShape conv_shape(const graph::Graph& g, const graph::Op& op) {
  const auto& o = std::get<graph::Conv2dOpts>(op.options);
  const auto& x = g.tensors[op.inputs[0]].shape;
  const auto& w = g.tensors[op.weights[0]].shape;
  return {static_cast<int>(x[0]), static_cast<int>(x[1]), static_cast<int>(x[2]), static_cast<int>(w[0]),
          o.kernel, o.stride};
}

Status add_winograd_weights(graph::Graph* g, int* added) {
  *added = 0;
  for (graph::Op& op : g->ops) {
    if (!std::holds_alternative<graph::Conv2dOpts>(op.options) || op.weights.size() != 2 || op.inputs.empty())
      continue;
    const graph::Tensor& w = g->tensors[op.weights[0]];
    const kernels::Conv2dShape cs = conv_shape(*g, op);
    if (!kernels::conv_winograd_pays(cs)) continue;
    if (w.packing != format::kPackingRowMajor)
      return Status(StatusCode::kInternal, "winograd: weight '" + w.name + "' is already packed");
    graph::Tensor u;
    u.name = w.name + ".winograd_u";
    u.kind = graph::TensorKind::Weight;
    // The tile the runtime would convert to for this feature map (conv_winograd_tile).
    const kernels::WinoTile tile = kernels::conv_winograd_tile(cs);
    const int64_t patch = kernels::conv_winograd_patch(cs.stride, tile);
    u.shape = {w.shape[0], w.shape[1], patch, patch};
    u.packing = format::winograd_packing_of_patch(static_cast<int>(patch));
    if (!w.data.empty()) {
      if (static_cast<int64_t>(w.data.size()) != w.numel())
        return Status(StatusCode::kInternal, "winograd: weight '" + w.name + "' has no data");
      u.data.resize(kernels::conv_winograd_weight_floats(cs, tile));
      kernels::pack_conv_weight_winograd(cs, w.data.data(), u.data.data(), nullptr, tile);
    }
    if (u.stored_floats() != kernels::conv_winograd_weight_floats(cs, tile))
      return Status(StatusCode::kInternal, "winograd: size of '" + u.name + "' disagrees with the kernels");
    op.weights.push_back(static_cast<int>(g->tensors.size()));
    g->tensors.push_back(std::move(u));  // invalidates w, read no more
    ++*added;
  }
  return Status::Ok();
}

}  // namespace osmi::convert
