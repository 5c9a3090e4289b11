// CPU backend over the scalar reference kernels. prepare() turns each verified op into a step
// holding its kernel's complete argument list (pointers into the arena and the mapped weights),
// so run() is a loop of std::visit calls: no lookups, no allocation.
#include <chrono>
#include <string>
#include <variant>
#include <vector>

#include "backend.h"
#include "model_checks.h"
#include "osmi/kernels/reference.h"

namespace osmi::detail {
namespace {

namespace k = osmi::kernels;

struct ConvStep { k::Conv2dShape s; const float *x, *w, *b, *res; k::Act act; float slope; float* y; };
struct AvgPoolStep { int c, h, w; const float* x; float* y; };
struct ConcatStep { std::vector<const float*> xs; std::vector<size_t> inner; size_t outer; float* y; };
struct ToTokensStep { int c, hw; const float* x; float* y; };
struct LinearStep { int m, kk, n; const float *x, *w, *b, *res; k::Act act; float slope; float* y; };
struct LayerNormStep { int m, n; const float *x, *res, *gamma, *beta; float eps; float* y; };
struct GroupNormStep { bool tokens; int rows, cols, groups; const float *x, *gamma, *beta; float eps; float* y; };
struct MhaStep { k::MhaShape s; k::MhaWeights w; const float *q, *qpos, *kv, *kpos; float *out, *scratch; };
struct EncoderStep { int l, e, heads, ff; float eps; k::EncoderLayerWeights w; const float *x, *pos; float *y, *scratch; };
struct DecoderStep { int lq, lk, e, heads, ff; float eps; k::DecoderLayerWeights w; const float *tgt, *mem, *qpos, *mpos; float *y, *scratch; };
struct PosEncStep { int h, w, feats; float temperature, scale, eps; float* p; };
struct SigmoidStep { size_t n; const float* x; float* y; };
struct MaxStep { int rows, cols, axis; const float* x; float* y; };
struct FillStep { size_t n; float value; float* y; };
struct SinkhornStep { int n1, n2; const float *src, *dst; double reg; int max_iter; double tol; double* scratch; float* cost; };

using StepArgs = std::variant<ConvStep, AvgPoolStep, ConcatStep, ToTokensStep, LinearStep,
                              LayerNormStep, GroupNormStep, MhaStep, EncoderStep, DecoderStep,
                              PosEncStep, SigmoidStep, MaxStep, FillStep, SinkhornStep>;
struct Step {
  StepArgs args;
  int stage;
};

void execute(const ConvStep& a) { k::conv2d_ref(a.s, a.x, a.w, a.b, a.res, a.act, a.slope, a.y); }
void execute(const AvgPoolStep& a) { k::avgpool2x2_ref(a.c, a.h, a.w, a.x, a.y); }
void execute(const ConcatStep& a) {
  k::concat_ref(static_cast<int>(a.xs.size()), a.xs.data(), a.inner.data(), a.outer, a.y);
}
void execute(const ToTokensStep& a) { k::nchw_to_tokens_ref(a.c, a.hw, a.x, a.y); }
void execute(const LinearStep& a) { k::linear_ref(a.m, a.kk, a.n, a.x, a.w, a.b, a.res, a.act, a.slope, a.y); }
void execute(const LayerNormStep& a) { k::layernorm_ref(a.m, a.n, a.x, a.res, a.gamma, a.beta, a.eps, a.y); }
void execute(const GroupNormStep& a) {
  if (a.tokens) k::groupnorm_tokens_ref(a.rows, a.cols, a.groups, a.x, a.gamma, a.beta, a.eps, a.y);
  else k::groupnorm_nchw_ref(a.rows, a.cols, a.groups, a.x, a.gamma, a.beta, a.eps, a.y);
}
void execute(const MhaStep& a) { k::mha_ref(a.s, a.w, a.q, a.qpos, a.kv, a.kpos, a.out, a.scratch); }
void execute(const EncoderStep& a) { k::encoder_layer_ref(a.l, a.e, a.heads, a.ff, a.eps, a.w, a.x, a.pos, a.y, a.scratch); }
void execute(const DecoderStep& a) {
  k::decoder_layer_ref(a.lq, a.lk, a.e, a.heads, a.ff, a.eps, a.w, a.tgt, a.mem, a.qpos, a.mpos, a.y, a.scratch);
}
void execute(const PosEncStep& a) { k::sine_posenc2d_ref(a.h, a.w, a.feats, a.temperature, a.scale, a.eps, a.p); }
void execute(const SigmoidStep& a) { k::sigmoid_ref(a.n, a.x, a.y); }
void execute(const MaxStep& a) { k::max_over_axis_ref(a.rows, a.cols, a.axis, a.x, a.y); }
void execute(const FillStep& a) {
  for (size_t i = 0; i < a.n; ++i) a.y[i] = a.value;
}
void execute(const SinkhornStep& a) {
  // The kernel works in float64 (spec §11); the point sets are widened into the scratch first.
  double* src = a.scratch;
  double* dst = src + 2 * static_cast<size_t>(a.n1);
  double* rest = dst + 2 * static_cast<size_t>(a.n2);
  for (int i = 0; i < 2 * a.n1; ++i) src[i] = a.src[i];
  for (int i = 0; i < 2 * a.n2; ++i) dst[i] = a.dst[i];
  const k::SinkhornResult r =
      k::sinkhorn_points_ref(a.n1, src, a.n2, dst, a.reg, a.max_iter, a.tol, rest);
  a.cost[0] = static_cast<float>(r.cost);
}

int dim(const Model& m, int tensor, int axis) {
  return static_cast<int>(m.graph().tensors()->Get(tensor)->shape()->Get(axis));
}
int rank(const Model& m, int tensor) {
  return static_cast<int>(m.graph().tensors()->Get(tensor)->shape()->size());
}
// Rows of a [..., n] tensor viewed as a matrix.
int rows_of(const Model& m, int tensor) {
  const int n = dim(m, tensor, rank(m, tensor) - 1);
  return static_cast<int>(element_count(m, tensor) / static_cast<size_t>(n));
}

class CpuReferenceBackend final : public Backend {
 public:
  Status prepare(const Model& model, unsigned char* arena) override;
  Status run(RunStats* stats) override;

 private:
  StepArgs bind(const fb::Op& op) const;
  const float* in(const fb::Op& op, int i) const { return input_data(*model_, arena_, op.inputs()->Get(i)); }
  const float* opt_in(const fb::Op& op, bool present, int i) const { return present ? in(op, i) : nullptr; }
  const float* w(const fb::Op& op, int i) const { return weight_data(*model_, op.weights()->Get(i)); }
  float* out(const fb::Op& op) const { return arena_data(*model_, arena_, op.outputs()->Get(0)); }
  float* scratch(const fb::Op& op) const { return arena_data(*model_, arena_, op.scratch()); }
  k::MhaWeights mha_w(const fb::Op& op, int first) const {
    return {w(op, first), w(op, first + 1), w(op, first + 2), w(op, first + 3)};
  }
  k::FfnNormWeights ffn_w(const fb::Op& op, int first) const {
    return {w(op, first), w(op, first + 1), w(op, first + 2), w(op, first + 3)};
  }
  k::LnWeights ln_w(const fb::Op& op, int first) const { return {w(op, first), w(op, first + 1)}; }

  const Model* model_ = nullptr;
  unsigned char* arena_ = nullptr;
  std::vector<Step> steps_;
};

StepArgs CpuReferenceBackend::bind(const fb::Op& op) const {
  const Model& m = *model_;
  const int x0 = op.inputs() && op.inputs()->size() ? op.inputs()->Get(0) : -1;
  const int y0 = op.outputs()->Get(0);
  switch (op.options_type()) {
    case fb::OpOptions::Conv2dOptions: {
      const auto& o = *op.options_as_Conv2dOptions();
      const k::Conv2dShape s{dim(m, x0, 0), dim(m, x0, 1), dim(m, x0, 2),
                             dim(m, op.weights()->Get(0), 0), o.kernel(), o.stride()};
      return ConvStep{s, in(op, 0), w(op, 0), w(op, 1), opt_in(op, o.has_residual(), 1),
                      static_cast<k::Act>(o.activation()), o.negative_slope(), out(op)};
    }
    case fb::OpOptions::AvgPool2dOptions:
      return AvgPoolStep{dim(m, x0, 0), dim(m, x0, 1), dim(m, x0, 2), in(op, 0), out(op)};
    case fb::OpOptions::ConcatOptions: {
      const int axis = op.options_as_ConcatOptions()->axis();
      ConcatStep c{{}, {}, 1, out(op)};
      for (int d = 0; d < axis; ++d) c.outer *= static_cast<size_t>(dim(m, x0, d));
      for (uint32_t i = 0; i < op.inputs()->size(); ++i) {
        c.xs.push_back(in(op, static_cast<int>(i)));
        c.inner.push_back(element_count(m, op.inputs()->Get(i)) / c.outer);
      }
      return c;
    }
    case fb::OpOptions::ToTokensOptions:
      return ToTokensStep{dim(m, x0, 0), dim(m, x0, 1) * dim(m, x0, 2), in(op, 0), out(op)};
    case fb::OpOptions::LinearOptions: {
      const auto& o = *op.options_as_LinearOptions();
      const int wt = op.weights()->Get(0);
      return LinearStep{rows_of(m, x0), dim(m, wt, 1), dim(m, wt, 0), in(op, 0), w(op, 0),
                        o.has_bias() ? w(op, 1) : nullptr, opt_in(op, o.has_residual(), 1),
                        static_cast<k::Act>(o.activation()), o.negative_slope(), out(op)};
    }
    case fb::OpOptions::LayerNormOptions: {
      const auto& o = *op.options_as_LayerNormOptions();
      return LayerNormStep{rows_of(m, x0), dim(m, x0, rank(m, x0) - 1), in(op, 0),
                           opt_in(op, o.has_residual(), 1), w(op, 0), w(op, 1), o.eps(), out(op)};
    }
    case fb::OpOptions::GroupNormOptions: {
      const auto& o = *op.options_as_GroupNormOptions();
      const bool tokens = o.layout() == fb::Layout::Tokens;
      const int rows = dim(m, x0, 0);
      const int cols = tokens ? dim(m, x0, 1) : dim(m, x0, 1) * dim(m, x0, 2);
      return GroupNormStep{tokens, rows, cols, o.groups(), in(op, 0), w(op, 0), w(op, 1), o.eps(), out(op)};
    }
    case fb::OpOptions::MultiHeadAttentionOptions: {
      const auto& o = *op.options_as_MultiHeadAttentionOptions();
      const int kpos = o.has_q_pos() ? 3 : 2;
      return MhaStep{{dim(m, x0, 0), dim(m, op.inputs()->Get(1), 0), o.embed_dim(), o.num_heads()},
                     mha_w(op, 0), in(op, 0), opt_in(op, o.has_q_pos(), 2), in(op, 1),
                     opt_in(op, o.has_k_pos(), kpos), out(op), scratch(op)};
    }
    case fb::OpOptions::TransformerEncoderLayerOptions: {
      const auto& o = *op.options_as_TransformerEncoderLayerOptions();
      const k::EncoderLayerWeights wts{mha_w(op, 0), ffn_w(op, 4), ln_w(op, 8), ln_w(op, 10)};
      return EncoderStep{dim(m, x0, 0), o.d_model(), o.nhead(), o.dim_ff(), o.eps(), wts,
                         in(op, 0), opt_in(op, o.has_pos(), 1), out(op), scratch(op)};
    }
    case fb::OpOptions::TransformerDecoderLayerOptions: {
      const auto& o = *op.options_as_TransformerDecoderLayerOptions();
      const k::DecoderLayerWeights wts{mha_w(op, 0), mha_w(op, 4), ffn_w(op, 8),
                                       ln_w(op, 12), ln_w(op, 14), ln_w(op, 16)};
      const int mpos = o.has_query_pos() ? 3 : 2;
      return DecoderStep{dim(m, x0, 0), dim(m, op.inputs()->Get(1), 0), o.d_model(), o.nhead(),
                         o.dim_ff(), o.eps(), wts, in(op, 0), in(op, 1),
                         opt_in(op, o.has_query_pos(), 2), opt_in(op, o.has_memory_pos(), mpos),
                         out(op), scratch(op)};
    }
    case fb::OpOptions::SinePosEnc2DOptions: {
      const auto& o = *op.options_as_SinePosEnc2DOptions();
      return PosEncStep{o.h(), o.w(), o.num_feats(), o.temperature(), o.scale(), o.eps(), out(op)};
    }
    case fb::OpOptions::SigmoidOptions:
      return SigmoidStep{element_count(m, x0), in(op, 0), out(op)};
    case fb::OpOptions::MaxOverAxisOptions:
      return MaxStep{dim(m, x0, 0), dim(m, x0, 1), op.options_as_MaxOverAxisOptions()->axis(),
                     in(op, 0), out(op)};
    case fb::OpOptions::FillOptions:
      return FillStep{element_count(m, y0), op.options_as_FillOptions()->value(), out(op)};
    case fb::OpOptions::SinkhornOptions: {
      const auto& o = *op.options_as_SinkhornOptions();
      return SinkhornStep{dim(m, x0, 0), dim(m, op.inputs()->Get(1), 0), in(op, 0), in(op, 1),
                          o.reg(), o.max_iter(), o.tol(),
                          reinterpret_cast<double*>(scratch(op)), out(op)};
    }
    case fb::OpOptions::NONE: break;
  }
  return FillStep{0, 0.0f, nullptr};  // unreachable: check_op rejected every other type
}

Status CpuReferenceBackend::prepare(const Model& model, unsigned char* arena) {
  model_ = &model;
  arena_ = arena;
  steps_.clear();
  const auto* ops = model.graph().ops();
  if (!ops) return Status::Ok();
  steps_.reserve(ops->size());
  for (const fb::Op* op : *ops) {
    steps_.push_back(Step{bind(*op), static_cast<int>(op->stage())});
  }
  return Status::Ok();
}

Status CpuReferenceBackend::run(RunStats* stats) {
  if (!stats) {
    for (const Step& s : steps_) std::visit([](const auto& a) { execute(a); }, s.args);
    return Status::Ok();
  }
  using Clock = std::chrono::steady_clock;
  *stats = RunStats{};
  const Clock::time_point start = Clock::now();
  Clock::time_point t = start;
  for (const Step& s : steps_) {
    std::visit([](const auto& a) { execute(a); }, s.args);
    const Clock::time_point now = Clock::now();
    stats->stage_ms[s.stage] += std::chrono::duration<double, std::milli>(now - t).count();
    t = now;
  }
  stats->total_ms = std::chrono::duration<double, std::milli>(t - start).count();
  return Status::Ok();
}

}  // namespace

std::unique_ptr<Backend> make_cpu_reference_backend() {
  return std::make_unique<CpuReferenceBackend>();
}

Status make_backend(Device device, std::unique_ptr<Backend>* out) {
  switch (device) {
    case Device::kCpu:
    case Device::kAuto:  // the CPU backend is the only one built
      *out = make_cpu_reference_backend();
      return Status::Ok();
    case Device::kCuda:
      return Status(StatusCode::kUnimplemented, "CUDA backend not built");
  }
  return Status(StatusCode::kInvalidArgument,
                "unknown device " + std::to_string(static_cast<int>(device)));
}

}  // namespace osmi::detail
