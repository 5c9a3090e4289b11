#include "graph_builder.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <stdexcept>

#include "osmi/container_writer.h"
#include "osmi/format.h"
#include "osmi/kernels/attention.h"
#include "osmi/kernels/conv.h"
#include "osmi/kernels/conv_winograd.h"
#include "osmi/kernels/gemm.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/transformer.h"

namespace osmi::test {

size_t TensorSpec::elements() const {
  size_t n = 1;
  for (int64_t d : shape) n *= static_cast<size_t>(d);
  return n;
}

int GraphBuilder::add_tensor(TensorSpec t) {
  tensors.push_back(std::move(t));
  return static_cast<int>(tensors.size()) - 1;
}

int GraphBuilder::input(const std::string& name, std::vector<int64_t> shape) {
  const int t = add_tensor({name, fb::TensorKind::Input, std::move(shape)});
  model_inputs.push_back(t);
  return t;
}
int GraphBuilder::activation(const std::string& name, std::vector<int64_t> shape) {
  return add_tensor({name, fb::TensorKind::Activation, std::move(shape)});
}
int GraphBuilder::scratch(const std::string& name, size_t bytes) {
  return add_tensor({name, fb::TensorKind::Scratch, {static_cast<int64_t>((bytes + 3) / 4)}});
}
int GraphBuilder::weight(const std::string& name, std::vector<int64_t> shape, float scale) {
  TensorSpec t{name, fb::TensorKind::Weight, std::move(shape)};
  std::uniform_real_distribution<float> u(-scale, scale);
  t.values.resize(t.elements());
  for (float& v : t.values) v = u(rng_);
  return add_tensor(std::move(t));
}
int GraphBuilder::weight_values(const std::string& name, std::vector<int64_t> shape,
                                std::vector<float> v) {
  TensorSpec t{name, fb::TensorKind::Weight, std::move(shape)};
  t.values = std::move(v);
  return add_tensor(std::move(t));
}
void GraphBuilder::mark_output(int tensor) {
  tensors[tensor].kind = fb::TensorKind::Output;
  model_outputs.push_back(tensor);
}
int GraphBuilder::add_op(OpSpec op) {
  ops.push_back(std::move(op));
  return static_cast<int>(ops.size()) - 1;
}

namespace {
// LayerNorm/GroupNorm gamma near 1 so the outputs stay O(1).
std::vector<float> near_one(std::mt19937& rng, size_t n) {
  std::uniform_real_distribution<float> u(0.8f, 1.2f);
  std::vector<float> v(n);
  for (float& x : v) x = u(rng);
  return v;
}
}  // namespace

int GraphBuilder::conv2d(const std::string& name, int x, int cout, int k, int stride,
                         fb::Activation act, int residual) {
  const auto xs = shape(x);
  const int w = weight(name + ".weight", {cout, xs[0], k, k}, 0.3f);
  const int b = weight(name + ".bias", {cout});
  const int64_t ho = (xs[1] + 2 * (k / 2) - k) / stride + 1, wo = (xs[2] + 2 * (k / 2) - k) / stride + 1;
  const int y = activation(name + ".out", {cout, ho, wo});
  OpSpec op{name, fb::OpOptions::Conv2dOptions,
            [=](flatbuffers::FlatBufferBuilder& f) {
              return fb::CreateConv2dOptions(f, k, stride, act, 0.1f, residual >= 0).Union();
            }};
  op.inputs = {x};
  if (residual >= 0) op.inputs.push_back(residual);
  op.outputs = {y};
  op.weights = {w, b};
  op.stage = fb::Stage::DarknetImg;
  op.stride = stride;
  add_op(std::move(op));
  return y;
}

int GraphBuilder::avgpool(const std::string& name, int x) {
  const auto xs = shape(x);
  const int y = activation(name + ".out", {xs[0], xs[1] / 2, xs[2] / 2});
  OpSpec op{name, fb::OpOptions::AvgPool2dOptions, [](flatbuffers::FlatBufferBuilder& f) {
              return fb::CreateAvgPool2dOptions(f, 2, 2).Union();
            }};
  op.inputs = {x};
  op.outputs = {y};
  op.stage = fb::Stage::Fusion;
  add_op(std::move(op));
  return y;
}

int GraphBuilder::to_tokens(const std::string& name, int x) {
  const auto xs = shape(x);
  const int y = activation(name + ".out", {xs[1] * xs[2], xs[0]});
  OpSpec op{name, fb::OpOptions::ToTokensOptions, [](flatbuffers::FlatBufferBuilder& f) {
              return fb::CreateToTokensOptions(f).Union();
            }};
  op.inputs = {x};
  op.outputs = {y};
  add_op(std::move(op));
  return y;
}

int GraphBuilder::linear(const std::string& name, int x, int n, fb::Activation act, bool bias,
                         int residual) {
  auto ys = shape(x);
  const int w = weight(name + ".weight", {n, ys.back()}, 0.3f);
  OpSpec op{name, fb::OpOptions::LinearOptions, [=](flatbuffers::FlatBufferBuilder& f) {
              return fb::CreateLinearOptions(f, act, 0.1f, residual >= 0, bias).Union();
            }};
  op.weights = {w};
  if (bias) op.weights.push_back(weight(name + ".bias", {n}));
  ys.back() = n;
  const int y = activation(name + ".out", ys);
  op.inputs = {x};
  if (residual >= 0) op.inputs.push_back(residual);
  op.outputs = {y};
  op.stage = fb::Stage::Language;
  add_op(std::move(op));
  return y;
}

int GraphBuilder::layernorm(const std::string& name, int x, int residual) {
  const auto xs = shape(x);
  const int g = weight_values(name + ".weight", {xs.back()}, near_one(rng_, xs.back()));
  const int b = weight(name + ".bias", {xs.back()}, 0.1f);
  const int y = activation(name + ".out", xs);
  OpSpec op{name, fb::OpOptions::LayerNormOptions, [=](flatbuffers::FlatBufferBuilder& f) {
              return fb::CreateLayerNormOptions(f, 1e-5f, residual >= 0).Union();
            }};
  op.inputs = {x};
  if (residual >= 0) op.inputs.push_back(residual);
  op.outputs = {y};
  op.weights = {g, b};
  add_op(std::move(op));
  return y;
}

int GraphBuilder::groupnorm_tokens(const std::string& name, int x, int groups) {
  const auto xs = shape(x);
  const int g = weight_values(name + ".weight", {xs[1]}, near_one(rng_, xs[1]));
  const int b = weight(name + ".bias", {xs[1]}, 0.1f);
  const int y = activation(name + ".out", xs);
  OpSpec op{name, fb::OpOptions::GroupNormOptions, [=](flatbuffers::FlatBufferBuilder& f) {
              return fb::CreateGroupNormOptions(f, groups, 1e-5f, fb::Layout::Tokens).Union();
            }};
  op.inputs = {x};
  op.outputs = {y};
  op.weights = {g, b};
  op.stage = fb::Stage::Otvp;
  add_op(std::move(op));
  return y;
}

namespace {
void add_mha_weights(GraphBuilder& g, const std::string& p, int64_t e, std::vector<int32_t>* w) {
  w->push_back(g.weight(p + ".in_proj_weight", {3 * e, e}, 0.3f));
  w->push_back(g.weight(p + ".in_proj_bias", {3 * e}, 0.1f));
  w->push_back(g.weight(p + ".out_proj.weight", {e, e}, 0.3f));
  w->push_back(g.weight(p + ".out_proj.bias", {e}, 0.1f));
}
void add_ffn_weights(GraphBuilder& g, const std::string& p, int64_t e, int64_t ff,
                     std::vector<int32_t>* w) {
  w->push_back(g.weight(p + ".linear1.weight", {ff, e}, 0.3f));
  w->push_back(g.weight(p + ".linear1.bias", {ff}, 0.1f));
  w->push_back(g.weight(p + ".linear2.weight", {e, ff}, 0.3f));
  w->push_back(g.weight(p + ".linear2.bias", {e}, 0.1f));
}
void add_norm_weights(GraphBuilder& g, const std::string& p, int64_t e, int count,
                      std::mt19937& rng, std::vector<int32_t>* w) {
  for (int i = 1; i <= count; ++i) {
    const std::string n = p + ".norm" + std::to_string(i);
    w->push_back(g.weight_values(n + ".weight", {e}, near_one(rng, e)));
    w->push_back(g.weight(n + ".bias", {e}, 0.1f));
  }
}
}  // namespace

int GraphBuilder::mha(const std::string& name, int q, int kv, int heads, int q_pos, int k_pos) {
  const int64_t lq = shape(q)[0], lk = shape(kv)[0], e = shape(q)[1];
  OpSpec op{name, fb::OpOptions::MultiHeadAttentionOptions,
            [=](flatbuffers::FlatBufferBuilder& f) {
              return fb::CreateMultiHeadAttentionOptions(f, static_cast<int>(e), heads,
                                                         q_pos >= 0, k_pos >= 0).Union();
            }};
  op.inputs = {q, kv};
  if (q_pos >= 0) op.inputs.push_back(q_pos);
  if (k_pos >= 0) op.inputs.push_back(k_pos);
  add_mha_weights(*this, name, e, &op.weights);
  op.outputs = {activation(name + ".out", {lq, e})};
  op.scratch = scratch(name + ".scratch",
                       4 * kernels::mha_scratch_floats({int(lq), int(lk), int(e), heads}));
  op.stage = fb::Stage::Sbae;
  op.heads = heads;
  const int y = op.outputs[0];
  add_op(std::move(op));
  return y;
}

int GraphBuilder::encoder(const std::string& name, int x, int heads, int ff, int pos) {
  const int64_t l = shape(x)[0], e = shape(x)[1];
  OpSpec op{name, fb::OpOptions::TransformerEncoderLayerOptions,
            [=](flatbuffers::FlatBufferBuilder& f) {
              return fb::CreateTransformerEncoderLayerOptions(f, int(e), heads, ff, 1e-5f, pos >= 0)
                  .Union();
            }};
  op.inputs = {x};
  if (pos >= 0) op.inputs.push_back(pos);
  add_mha_weights(*this, name + ".self_attn", e, &op.weights);
  add_ffn_weights(*this, name, e, ff, &op.weights);
  add_norm_weights(*this, name, e, 2, rng_, &op.weights);
  op.outputs = {activation(name + ".out", {l, e})};
  op.scratch = scratch(name + ".scratch",
                       4 * kernels::encoder_layer_scratch_floats(int(l), int(e), heads, ff));
  op.stage = fb::Stage::Otvp;
  op.heads = heads;
  const int y = op.outputs[0];
  add_op(std::move(op));
  return y;
}

int GraphBuilder::decoder(const std::string& name, int tgt, int mem, int heads, int ff, int qpos,
                          int mpos) {
  const int64_t lq = shape(tgt)[0], lk = shape(mem)[0], e = shape(tgt)[1];
  OpSpec op{name, fb::OpOptions::TransformerDecoderLayerOptions,
            [=](flatbuffers::FlatBufferBuilder& f) {
              return fb::CreateTransformerDecoderLayerOptions(f, int(e), heads, ff, 1e-5f,
                                                              qpos >= 0, mpos >= 0).Union();
            }};
  op.inputs = {tgt, mem};
  if (qpos >= 0) op.inputs.push_back(qpos);
  if (mpos >= 0) op.inputs.push_back(mpos);
  add_mha_weights(*this, name + ".self_attn", e, &op.weights);
  add_mha_weights(*this, name + ".multihead_attn", e, &op.weights);
  add_ffn_weights(*this, name, e, ff, &op.weights);
  add_norm_weights(*this, name, e, 3, rng_, &op.weights);
  op.outputs = {activation(name + ".out", {lq, e})};
  op.scratch = scratch(name + ".scratch", 4 * kernels::decoder_layer_scratch_floats(
                                                  int(lq), int(lk), int(e), heads, ff));
  op.stage = fb::Stage::Sbae;
  op.heads = heads;
  const int y = op.outputs[0];
  add_op(std::move(op));
  return y;
}

int GraphBuilder::concat(const std::string& name, std::vector<int> xs, int axis) {
  auto ys = shape(xs[0]);
  for (size_t i = 1; i < xs.size(); ++i) ys[axis] += shape(xs[i])[axis];
  OpSpec op{name, fb::OpOptions::ConcatOptions, [=](flatbuffers::FlatBufferBuilder& f) {
              return fb::CreateConcatOptions(f, axis).Union();
            }};
  op.inputs.assign(xs.begin(), xs.end());
  op.outputs = {activation(name + ".out", ys)};
  const int y = op.outputs[0];
  add_op(std::move(op));
  return y;
}

int GraphBuilder::sigmoid(const std::string& name, int x) {
  OpSpec op{name, fb::OpOptions::SigmoidOptions, [](flatbuffers::FlatBufferBuilder& f) {
              return fb::CreateSigmoidOptions(f).Union();
            }};
  op.inputs = {x};
  op.outputs = {activation(name + ".out", shape(x))};
  const int y = op.outputs[0];
  add_op(std::move(op));
  return y;
}

int GraphBuilder::posenc(const std::string& name, int h, int w, int feats) {
  OpSpec op{name, fb::OpOptions::SinePosEnc2DOptions, [=](flatbuffers::FlatBufferBuilder& f) {
              return fb::CreateSinePosEnc2DOptions(f, h, w, feats).Union();
            }};
  op.outputs = {activation(name + ".out", {int64_t{h} * w, 2 * int64_t{feats}})};
  const int y = op.outputs[0];
  add_op(std::move(op));
  return y;
}

int GraphBuilder::max_over_axis(const std::string& name, int x, int axis) {
  OpSpec op{name, fb::OpOptions::MaxOverAxisOptions, [=](flatbuffers::FlatBufferBuilder& f) {
              return fb::CreateMaxOverAxisOptions(f, axis).Union();
            }};
  op.inputs = {x};
  op.outputs = {activation(name + ".out", {axis == 0 ? shape(x)[1] : shape(x)[0]})};
  const int y = op.outputs[0];
  add_op(std::move(op));
  return y;
}

int GraphBuilder::sinkhorn(const std::string& name, int src, int dst, double reg) {
  const int n1 = int(shape(src)[0]), n2 = int(shape(dst)[0]);
  OpSpec op{name, fb::OpOptions::SinkhornOptions, [=](flatbuffers::FlatBufferBuilder& f) {
              return fb::CreateSinkhornOptions(f, reg, 1000, 1e-9).Union();
            }};
  op.inputs = {src, dst};
  op.outputs = {activation(name + ".out", {1})};
  op.scratch = scratch(name + ".scratch",
                       8 * (2 * size_t(n1) + 2 * size_t(n2) +
                            kernels::sinkhorn_points_scratch_doubles(n1, n2)));
  const int y = op.outputs[0];
  add_op(std::move(op));
  return y;
}

int GraphBuilder::add_winograd_u(const std::string& op_name, int stride, kernels::WinoTile tile) {
  OpSpec* op = nullptr;
  for (OpSpec& o : ops)
    if (o.name == op_name) op = &o;
  if (!op) throw std::invalid_argument("add_winograd_u: no op " + op_name);
  const auto& ws = shape(op->weights[0]);
  const auto& xs = shape(op->inputs[0]);
  const kernels::Conv2dShape cs{int(xs[0]), int(xs[1]), int(xs[2]), int(ws[0]), 3, stride};
  std::vector<float> u(kernels::conv_winograd_weight_floats(cs, tile));
  if (tensors[op->weights[0]].packing == format::kPackingConvRowTile12)
    kernels::pack_conv_weight_winograd_from_tiles(cs, values(op->weights[0]), u.data(), nullptr, tile);
  else
    kernels::pack_conv_weight_winograd(cs, values(op->weights[0]), u.data(), nullptr, tile);
  const int64_t patch = kernels::conv_winograd_patch(stride, tile);
  const int t = weight_values(op_name + ".u", {ws[0], ws[1], patch, patch}, std::move(u));
  tensors[t].packing = format::winograd_packing_of_patch(static_cast<int>(patch));
  tensors[t].size_override = static_cast<int64_t>(tensors[t].values.size() * 4);
  op->weights.push_back(t);  // ops is not resized by adding a tensor: op stays valid
  return t;
}

void GraphBuilder::pack_weights() {
  auto pack = [&](int t, uint32_t packing) {
    TensorSpec& w = tensors[t];
    if (w.packing == packing) return;
    const int rows = static_cast<int>(w.shape[0]);
    const int per_row = static_cast<int>(w.elements() / w.shape[0]);
    std::vector<float> p;
    if (packing == format::kPackingGemmPanel16) {
      p.resize(kernels::packed_weight_floats(rows, per_row));
      kernels::pack_weight_nk(rows, per_row, w.values.data(), p.data());
    } else {
      const kernels::Conv2dShape cs{static_cast<int>(w.shape[1]), 1, 1, rows,
                                    static_cast<int>(w.shape[2]), 1};
      p.resize(kernels::conv_weight_floats(cs));
      kernels::pack_conv_weight(cs, w.values.data(), p.data());
    }
    w.values = std::move(p);
    w.packing = packing;
    w.size_override = static_cast<int64_t>(w.values.size() * 4);
  };
  auto grow_scratch = [&](OpSpec& op, size_t floats) {
    if (op.scratch < 0) {
      op.scratch = scratch(op.name + ".scratch", floats * 4);
      return;
    }
    TensorSpec& s = tensors[op.scratch];
    s.shape[0] = std::max<int64_t>(s.shape[0], static_cast<int64_t>(floats));
  };
  for (OpSpec& op : ops) {
    const int x0 = op.inputs.empty() ? -1 : op.inputs[0];
    switch (op.type) {
      case fb::OpOptions::Conv2dOptions: {
        const auto& ws = tensors[op.weights[0]].shape;
        const auto& xs = tensors[x0].shape;
        const kernels::Conv2dShape cs{int(xs[0]), int(xs[1]), int(xs[2]), int(ws[0]), int(ws[2]),
                                      op.stride};
        pack(op.weights[0], format::kPackingConvRowTile12);
        grow_scratch(op, kernels::conv2d_scratch_floats(cs, 1));
        break;
      }
      case fb::OpOptions::LinearOptions:
        pack(op.weights[0], format::kPackingGemmPanel16);
        break;
      case fb::OpOptions::MultiHeadAttentionOptions: {
        const int e = int(tensors[x0].shape[1]);
        if (e % kernels::kGemmNr) break;
        for (int i : {0, 2}) pack(op.weights[i], format::kPackingGemmPanel16);
        break;
      }
      case fb::OpOptions::TransformerEncoderLayerOptions: {
        const int l = int(tensors[x0].shape[0]), e = int(tensors[x0].shape[1]);
        const int ff = int(tensors[op.weights[4]].shape[0]);
        if (e % kernels::kGemmNr) break;
        for (int i : {0, 2, 4, 6}) pack(op.weights[i], format::kPackingGemmPanel16);
        grow_scratch(op, kernels::encoder_layer_packed_scratch_floats(l, e, op.heads, ff, 1));
        break;
      }
      case fb::OpOptions::TransformerDecoderLayerOptions: {
        const int lq = int(tensors[x0].shape[0]), e = int(tensors[x0].shape[1]);
        const int lk = int(tensors[op.inputs[1]].shape[0]);
        const int ff = int(tensors[op.weights[8]].shape[0]);
        if (e % kernels::kGemmNr) break;
        for (int i : {0, 2, 4, 6, 8, 10}) pack(op.weights[i], format::kPackingGemmPanel16);
        grow_scratch(op, kernels::decoder_layer_packed_scratch_floats(lq, lk, e, op.heads, ff, 1));
        break;
      }
      default: break;
    }
  }
}

void GraphBuilder::plan() {
  uint64_t data = 0, arena = 0;
  for (TensorSpec& t : tensors) {
    uint64_t bytes = t.elements() * 4;
    if (t.kind == fb::TensorKind::Weight && t.size_override > int64_t(bytes) &&
        t.values.size() * 4 == uint64_t(t.size_override))
      bytes = uint64_t(t.size_override);  // packed weight (pack_weights)
    if (t.kind == fb::TensorKind::Weight) {
      t.offset = data;
      data = format::align_up(data + bytes, 64);
    } else {
      t.offset = arena;
      arena = format::align_up(arena + bytes, alignment);
    }
  }
  arena_bytes = arena;
  data_bytes = data;
  planned_ = true;
}

std::vector<uint8_t> GraphBuilder::finish() {
  if (!planned_) plan();
  // Weights moved past data_bytes by a test are not copied: the section keeps its planned size.
  std::vector<uint8_t> data(data_bytes, 0);
  flatbuffers::FlatBufferBuilder f;
  std::vector<flatbuffers::Offset<fb::Tensor>> ts;
  for (const TensorSpec& t : tensors) {
    if (t.kind == fb::TensorKind::Weight && t.offset + t.values.size() * 4 <= data.size()) {
      std::memcpy(data.data() + t.offset, t.values.data(), t.values.size() * 4);
    }
    const uint64_t size = t.size_override >= 0 ? uint64_t(t.size_override) : t.elements() * 4;
    ts.push_back(fb::CreateTensorDirect(f, t.name.c_str(), t.dtype, t.kind, &t.shape, t.offset,
                                        size, t.packing));
  }
  std::vector<flatbuffers::Offset<fb::Op>> os;
  for (const OpSpec& o : ops) {
    const auto options = o.options ? o.options(f) : flatbuffers::Offset<void>();
    os.push_back(fb::CreateOpDirect(f, o.name.c_str(), &o.inputs, &o.outputs, &o.weights,
                                    o.scratch, o.type, options, o.stage));
  }
  const auto plan_fb = fb::CreateMemoryPlan(f, arena_bytes, arena_bytes, alignment);
  const auto root = fb::CreateModelDirect(f, schema_version, "graph_builder (tests)", 0, &ts, &os,
                                          &model_inputs, &model_outputs, plan_fb, 0, 0);
  fb::FinishModelBuffer(f, root);
  return build_container(f.GetBufferPointer(), f.GetSize(), data.data(), data.size());
}

LoadedImage load_image(const std::vector<uint8_t>& image, bool verify_checksum) {
  LoadedImage out;
  const size_t n = std::max<size_t>(image.size(), 1);
  out.buffer.reset(static_cast<unsigned char*>(std::aligned_alloc(64, format::align_up(n, 64))),
                   std::free);
  if (!image.empty()) std::memcpy(out.buffer.get(), image.data(), image.size());
  LoadOptions opts;
  opts.verify_checksum = verify_checksum;
  out.status = Model::from_buffer(out.buffer.get(), image.size(), opts, &out.model);
  return out;
}

void reseal(std::vector<uint8_t>* image) {
  const uint64_t sum = format::container_checksum(image->data(), image->size());
  std::memcpy(image->data() + format::kChecksumFieldOffset, &sum, 8);
}

}  // namespace osmi::test
