#include "cli/graph_stats.h"

#include "osmi/format.h"

#include "osmi/osmi_model_generated.h"

namespace osmi::cli {
namespace {

int64_t dim(const fb::Model& m, int tensor, int axis) {
  const fb::Tensor* t = m.tensors()->Get(static_cast<flatbuffers::uoffset_t>(tensor));
  int n = static_cast<int>(t->shape()->size());
  if (axis < 0) axis += n;
  return t->shape()->Get(static_cast<flatbuffers::uoffset_t>(axis));
}

uint64_t numel(const fb::Model& m, int tensor) {
  const fb::Tensor* t = m.tensors()->Get(static_cast<flatbuffers::uoffset_t>(tensor));
  uint64_t n = 1;
  for (int64_t d : *t->shape()) n *= static_cast<uint64_t>(d);
  return n;
}

// q, k, v and output projections plus QK^T and AV.
uint64_t mha_macs(uint64_t lq, uint64_t lk, uint64_t e) {
  return lq * e * e + 2 * lk * e * e + 2 * lq * lk * e + lq * e * e;
}

}  // namespace

uint64_t op_macs(const fb::Model& m, const fb::Op& op) {
  const auto in = [&](int i) { return op.inputs()->Get(static_cast<flatbuffers::uoffset_t>(i)); };
  const auto out0 = op.outputs()->Get(0);
  switch (op.options_type()) {
    case fb::OpOptions::Conv2dOptions: {
      const int w = op.weights()->Get(0);
      // weight [Cout,Cin,k,k] used once per output pixel
      return numel(m, w) * static_cast<uint64_t>(dim(m, out0, 1) * dim(m, out0, 2));
    }
    case fb::OpOptions::LinearOptions: {
      // x may be [K] or [M,K]: M = numel(x) / K, each row uses every weight once.
      const int w = op.weights()->Get(0);
      const uint64_t k = static_cast<uint64_t>(dim(m, w, 1));
      return numel(m, w) * (numel(m, in(0)) / k);
    }
    case fb::OpOptions::MultiHeadAttentionOptions:
      return mha_macs(dim(m, in(0), 0), dim(m, in(1), 0), dim(m, in(0), 1));
    case fb::OpOptions::TransformerEncoderLayerOptions: {
      const auto* o = op.options_as_TransformerEncoderLayerOptions();
      const uint64_t l = dim(m, in(0), 0), e = o->d_model(), ff = o->dim_ff();
      return mha_macs(l, l, e) + 2 * l * e * ff;
    }
    case fb::OpOptions::TransformerDecoderLayerOptions: {
      const auto* o = op.options_as_TransformerDecoderLayerOptions();
      const uint64_t lq = dim(m, in(0), 0), lk = dim(m, in(1), 0), e = o->d_model(), ff = o->dim_ff();
      return mha_macs(lq, lq, e) + mha_macs(lq, lk, e) + 2 * lq * e * ff;
    }
    default:
      return 0;  // norms, pooling, activations, concat, pos-enc: not counted (spec §1)
  }
}

uint64_t graph_macs(const fb::Model& m) {
  uint64_t total = 0;
  for (const fb::Op* op : *m.ops()) total += op_macs(m, *op);
  return total;
}

uint64_t weight_scalars(const fb::Model& m) {
  uint64_t total = 0;
  for (flatbuffers::uoffset_t i = 0; i < m.tensors()->size(); ++i) {
    const fb::Tensor& t = *m.tensors()->Get(i);
    if (t.kind() == fb::TensorKind::Weight && !format::is_winograd_packing(t.packing()))
      total += numel(m, static_cast<int>(i));
  }
  return total;
}

uint64_t winograd_weight_bytes(const fb::Model& m, int* tensors) {
  uint64_t total = 0;
  *tensors = 0;
  for (const fb::Tensor* t : *m.tensors()) {
    if (t->kind() == fb::TensorKind::Weight && format::is_winograd_packing(t->packing())) {
      total += t->size();
      ++*tensors;
    }
  }
  return total;
}

}  // namespace osmi::cli
