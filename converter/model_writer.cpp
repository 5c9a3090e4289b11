#include "model_writer.h"

#include <cstring>
#include <type_traits>

#include "osmi/format.h"
#include "osmi/osmi_model_generated.h"

namespace osmi::convert {
namespace {

namespace f = osmi::fb;
using flatbuffers::FlatBufferBuilder;
using flatbuffers::Offset;

f::Activation act(graph::Act a) { return static_cast<f::Activation>(a); }

std::pair<f::OpOptions, Offset<void>> options(FlatBufferBuilder& b, const graph::OpOptions& o) {
  return std::visit(
      [&](const auto& v) -> std::pair<f::OpOptions, Offset<void>> {
        using T = std::decay_t<decltype(v)>;
        if constexpr (std::is_same_v<T, graph::Conv2dOpts>) {
          return {f::OpOptions::Conv2dOptions,
                  f::CreateConv2dOptions(b, v.kernel, v.stride, act(v.act), v.slope,
                                         v.has_residual).Union()};
        } else if constexpr (std::is_same_v<T, graph::AvgPool2dOpts>) {
          return {f::OpOptions::AvgPool2dOptions,
                  f::CreateAvgPool2dOptions(b, v.kernel, v.stride).Union()};
        } else if constexpr (std::is_same_v<T, graph::ConcatOpts>) {
          return {f::OpOptions::ConcatOptions, f::CreateConcatOptions(b, v.axis).Union()};
        } else if constexpr (std::is_same_v<T, graph::ToTokensOpts>) {
          return {f::OpOptions::ToTokensOptions, f::CreateToTokensOptions(b).Union()};
        } else if constexpr (std::is_same_v<T, graph::LinearOpts>) {
          return {f::OpOptions::LinearOptions,
                  f::CreateLinearOptions(b, act(v.act), v.slope, v.has_residual, v.has_bias)
                      .Union()};
        } else if constexpr (std::is_same_v<T, graph::LayerNormOpts>) {
          return {f::OpOptions::LayerNormOptions,
                  f::CreateLayerNormOptions(b, v.eps, v.has_residual).Union()};
        } else if constexpr (std::is_same_v<T, graph::GroupNormOpts>) {
          return {f::OpOptions::GroupNormOptions,
                  f::CreateGroupNormOptions(b, v.groups, v.eps, static_cast<f::Layout>(v.layout))
                      .Union()};
        } else if constexpr (std::is_same_v<T, graph::EncoderLayerOpts>) {
          return {f::OpOptions::TransformerEncoderLayerOptions,
                  f::CreateTransformerEncoderLayerOptions(b, v.d_model, v.nhead, v.dim_ff, v.eps,
                                                          v.has_pos).Union()};
        } else if constexpr (std::is_same_v<T, graph::DecoderLayerOpts>) {
          return {f::OpOptions::TransformerDecoderLayerOptions,
                  f::CreateTransformerDecoderLayerOptions(b, v.d_model, v.nhead, v.dim_ff, v.eps,
                                                          v.has_query_pos, v.has_memory_pos)
                      .Union()};
        } else if constexpr (std::is_same_v<T, graph::SinePosEnc2DOpts>) {
          return {f::OpOptions::SinePosEnc2DOptions,
                  f::CreateSinePosEnc2DOptions(b, v.h, v.w, v.num_feats, v.temperature, v.scale,
                                               v.eps).Union()};
        } else if constexpr (std::is_same_v<T, graph::SigmoidOpts>) {
          return {f::OpOptions::SigmoidOptions, f::CreateSigmoidOptions(b).Union()};
        } else if constexpr (std::is_same_v<T, graph::MaxOverAxisOpts>) {
          return {f::OpOptions::MaxOverAxisOptions, f::CreateMaxOverAxisOptions(b, v.axis).Union()};
        } else {
          static_assert(std::is_same_v<T, graph::FillOpts>);
          return {f::OpOptions::FillOptions, f::CreateFillOptions(b, v.value).Union()};
        }
      },
      o);
}

Offset<f::ModelConfig> config(FlatBufferBuilder& b, const graph::ModelConfig& c) {
  const std::vector<int32_t> blocks(c.blocks.begin(), c.blocks.end());
  return f::CreateModelConfigDirect(b, c.H, c.W, c.w0, &blocks, c.neck_blocks, c.d_sbae, c.h_sbae,
                                    c.ff_sbae, c.n_crs, c.d_llp, c.d_vci, c.d_os, c.d_ova,
                                    c.N_near, c.d, c.h, c.ff, c.n_enc, c.n_dec, c.N_q,
                                    c.pixel_scale, c.bn_eps, c.ln_eps, c.gn_groups, c.pml_reg,
                                    c.use_vci, c.use_ova, c.use_seg);
}

}  // namespace

Status serialize_model(const graph::Graph& g, const GraphLifetimes& lifetimes,
                       const ArenaPlan& plan, SerializedModel* out, const std::string& text_encoder) {
  if (!g.has_weight_data)
    return Status(StatusCode::kInvalidArgument,
                  "writer: the graph was built without weights (plan-only) and cannot be written");
  if (plan.offsets.size() != lifetimes.tensor_ids.size())
    return Status(StatusCode::kInternal, "writer: plan does not match the arena tensors");
  std::vector<uint64_t> arena_offset(g.tensors.size(), 0);
  for (size_t i = 0; i < lifetimes.tensor_ids.size(); ++i)
    arena_offset[lifetimes.tensor_ids[i]] = plan.offsets[i];

  // Weights data section: each tensor at the next multiple of 64, zero padding between.
  SerializedModel s;
  std::vector<uint64_t> data_offset(g.tensors.size(), 0);
  for (size_t t = 0; t < g.tensors.size(); ++t) {
    const graph::Tensor& w = g.tensors[t];
    if (w.kind != graph::TensorKind::Weight) continue;
    if (w.data.size() != w.stored_floats())
      return Status(StatusCode::kInternal, "writer: weight '" + w.name + "' has no data");
    const uint64_t off = format::align_up(s.data.size(), format::kDataAlignment);
    data_offset[t] = off;
    s.data.resize(off + w.bytes(), 0);
    std::memcpy(s.data.data() + off, w.data.data(), w.bytes());
  }
  s.data.resize(format::align_up(s.data.size(), format::kDataAlignment), 0);

  FlatBufferBuilder b(1 << 16);
  std::vector<Offset<f::Tensor>> tensors;
  for (size_t t = 0; t < g.tensors.size(); ++t) {
    const graph::Tensor& x = g.tensors[t];
    const bool weight = x.kind == graph::TensorKind::Weight;
    tensors.push_back(f::CreateTensorDirect(
        b, x.name.c_str(), f::DType::F32, static_cast<f::TensorKind>(x.kind), &x.shape,
        weight ? data_offset[t] : arena_offset[t], x.bytes(),
        weight ? x.packing : format::kPackingRowMajor));
  }
  std::vector<Offset<f::Op>> ops;
  for (const graph::Op& op : g.ops) {
    auto [type, opts] = options(b, op.options);
    ops.push_back(f::CreateOpDirect(b, op.name.c_str(), &op.inputs, &op.outputs, &op.weights,
                                    op.scratch, type, opts, static_cast<f::Stage>(op.stage)));
  }
  const auto cfg = config(b, g.config);
  const auto mem = f::CreateMemoryPlan(b, plan.arena_bytes, plan.lower_bound_bytes,
                                       static_cast<uint32_t>(plan.alignment));
  const auto root = f::CreateModelDirect(b, format::kSchemaVersion, kProducer, cfg, &tensors, &ops,
                                         &g.inputs, &g.outputs, mem, g.param_count,
                                         graph::graph_macs(g),
                                         text_encoder.empty() ? nullptr : text_encoder.c_str());
  f::FinishModelBuffer(b, root);
  s.flatbuffer.assign(b.GetBufferPointer(), b.GetBufferPointer() + b.GetSize());
  *out = std::move(s);
  return Status::Ok();
}

}  // namespace osmi::convert
