#include "graph/ir.h"

#include <type_traits>

#include "osmi/format.h"
#include "osmi/kernels/conv.h"
#include "osmi/kernels/gemm.h"

namespace osmi::graph {
namespace {

// nn.MultiheadAttention: q/k/v/out projections plus QK^T and AV (spec §1).
uint64_t mha_macs(uint64_t lq, uint64_t lk, uint64_t e) {
  return lq * e * e + 2 * lk * e * e + 2 * lq * lk * e + lq * e * e;
}

uint64_t dim(const Tensor& t, size_t i) { return static_cast<uint64_t>(t.shape[i]); }

}  // namespace

uint64_t Tensor::stored_floats() const {
  const uint64_t n = static_cast<uint64_t>(numel());
  if (packing == format::kPackingRowMajor || shape.size() < 2) return n;
  const uint64_t rows = static_cast<uint64_t>(shape[0]), per_row = n / rows;
  // GemmPanel16: 16-row panels; ConvRowTile12 and the Winograd U ([Cout,Cin,a,a]: a² planes of
  // 12-channel tiles, the same count as 12-row tiles of Cin·a²): 12.
  const uint64_t tile = packing == format::kPackingGemmPanel16 ? kernels::kGemmNr
                                                                : kernels::kConvRowTile;
  return (rows + tile - 1) / tile * tile * per_row;
}

uint64_t op_macs(const Graph& g, const Op& op) {
  const Tensor& y = g.tensors[op.outputs[0]];
  return std::visit(
      [&](const auto& o) -> uint64_t {
        using T = std::decay_t<decltype(o)>;
        if constexpr (std::is_same_v<T, Conv2dOpts>) {
          const Tensor& w = g.tensors[op.weights[0]];  // [cout, cin, k, k]
          return static_cast<uint64_t>(w.numel()) * dim(y, 1) * dim(y, 2);
        } else if constexpr (std::is_same_v<T, LinearOpts>) {
          const Tensor& w = g.tensors[op.weights[0]];  // [n, k]
          const uint64_t m = static_cast<uint64_t>(y.numel()) / dim(w, 0);
          return m * static_cast<uint64_t>(w.numel());
        } else if constexpr (std::is_same_v<T, EncoderLayerOpts>) {
          const uint64_t l = dim(y, 0), e = o.d_model, ff = o.dim_ff;
          return mha_macs(l, l, e) + 2 * l * e * ff;
        } else if constexpr (std::is_same_v<T, DecoderLayerOpts>) {
          const uint64_t lq = dim(y, 0), e = o.d_model, ff = o.dim_ff;
          const uint64_t lk = dim(g.tensors[op.inputs[1]], 0);
          return mha_macs(lq, lq, e) + mha_macs(lq, lk, e) + 2 * lq * e * ff;
        } else {
          return 0;  // pooling, norms, concat, activations, positional encodings (spec §1)
        }
      },
      op.options);
}

uint64_t graph_macs(const Graph& g) {
  uint64_t n = 0;
  for (const Op& op : g.ops) n += op_macs(g, op);
  return n;
}

const char* op_type_name(const OpOptions& o) {
  static const char* kNames[] = {"Conv2d",    "AvgPool2d",   "Concat",
                                 "ToTokens",  "Linear",      "LayerNorm",
                                 "GroupNorm", "TransformerEncoderLayer",
                                 "TransformerDecoderLayer",  "SinePosEnc2D",
                                 "Sigmoid",   "MaxOverAxis", "Fill"};
  static_assert(std::variant_size_v<OpOptions> == sizeof(kNames) / sizeof(kNames[0]));
  return kNames[o.index()];
}

}  // namespace osmi::graph
