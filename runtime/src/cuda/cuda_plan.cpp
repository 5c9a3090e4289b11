// Binding of the verified graph to device steps (see cuda_plan.h). Shapes and indices were
// verified at load (op_checks.cpp), so only device-specific limits are checked here.
#include "cuda/cuda_plan.h"

#include <algorithm>
#include <string>

#include "backend.h"
#include "cuda/launch_config.h"
#include "cuda/packed_index.h"
#include "model_checks.h"
#include "osmi/format.h"

namespace osmi::cuda {

static_assert(kRowMajor == format::kPackingRowMajor);
static_assert(kGemmPanel16 == format::kPackingGemmPanel16);
static_assert(kConvRowTile12 == format::kPackingConvRowTile12);

namespace {

constexpr size_t kScratchAlign = 256;

class Binder {
 public:
  Binder(const Model& m, const Bases& b, Plan* p) : m_(m), b_(b), p_(p) {}

  Status bind(int op_index, const fb::Op& op);

 private:
  const fb::Tensor& t(int i) const { return *m_.graph().tensors()->Get(i); }
  int dim(int tensor, int axis) const { return static_cast<int>(t(tensor).shape()->Get(axis)); }
  int rank(int tensor) const { return static_cast<int>(t(tensor).shape()->size()); }
  int rows_of(int tensor) const {
    const int n = dim(tensor, rank(tensor) - 1);
    return static_cast<int>(detail::element_count(m_, tensor) / static_cast<size_t>(n));
  }
  // Every weight the steps read is bound here, so the plan's weight_bytes covers them all.
  const float* weight(int tensor) const {
    const fb::Tensor& w = t(tensor);
    p_->weight_bytes = std::max(p_->weight_bytes, static_cast<size_t>(w.offset() + w.size()));
    return reinterpret_cast<const float*>(b_.weights + w.offset());
  }
  float* arena(int tensor) const { return reinterpret_cast<float*>(b_.arena + t(tensor).offset()); }
  const float* input(int tensor) const {
    return t(tensor).kind() == fb::TensorKind::Weight ? weight(tensor) : arena(tensor);
  }
  const float* in(const fb::Op& op, int i) const { return input(op.inputs()->Get(i)); }
  const float* opt_in(const fb::Op& op, bool present, int i) const { return present ? in(op, i) : nullptr; }
  float* out(const fb::Op& op) const { return arena(op.outputs()->Get(0)); }
  int wt(const fb::Op& op, int i) const { return op.weights()->Get(i); }
  const float* w(const fb::Op& op, int i) const { return weight(wt(op, i)); }
  // Scratch floats for the op being bound: offsets restart at 0 for each op (ops run in order
  // on one stream, so they share the buffer); the plan keeps the largest need.
  float* scratch_floats(size_t n) {
    const size_t off = op_scratch_;
    op_scratch_ += (n * sizeof(float) + kScratchAlign - 1) / kScratchAlign * kScratchAlign;
    p_->scratch_bytes = std::max(p_->scratch_bytes, op_scratch_);
    return reinterpret_cast<float*>(b_.scratch + off);
  }
  void push(StepArgs a) { p_->steps.push_back(Step{std::move(a), stage_, op_index_}); }

  // Linear on tokens x [rows][k] (+ x_add) with weight rows row0..row0+n of a [*, k] weight.
  void linear(int rows, int n, int k, const float* x, const float* x_add, int w_tensor, int row0,
              const float* bias, const float* res, Act act, float slope, float* y) {
    GemmStep g;
    g.m = n; g.n = rows; g.k = k;
    g.a = weight(w_tensor); g.a_packing = t(w_tensor).packing(); g.a_row0 = row0;
    g.b_src = BSource::kTokens; g.x = x; g.x_add = x_add;
    g.bias = bias; g.residual = res; g.act = act; g.slope = slope;
    g.y = y; g.ys_m = 1; g.ys_n = n;
    push(g);
  }
  // nn.MultiheadAttention: weights at slots first..first+3; out (+ residual) [lq][e].
  Status mha(const fb::Op& op, int first, int lq, int lk, int e, int heads, const float* q_in,
             const float* q_pos, const float* kv, const float* k_pos, const float* residual,
             float* outp) {
    if (heads <= 0 || e % heads != 0 || e / heads > kMaxHeadDim) {
      return Status(StatusCode::kUnimplemented,
                    "op '" + name(op) + "': attention head dim " + std::to_string(heads > 0 ? e / heads : 0) +
                        " is not supported by the CUDA kernel (at most " + std::to_string(kMaxHeadDim) + ")");
    }
    const int in_w = wt(op, first);
    const float* in_b = w(op, first + 1);
    float* q = scratch_floats(static_cast<size_t>(lq) * e);
    float* k = scratch_floats(static_cast<size_t>(lk) * e);
    float* v = scratch_floats(static_cast<size_t>(lk) * e);
    float* o = scratch_floats(static_cast<size_t>(lq) * e);
    linear(lq, e, e, q_in, q_pos, in_w, 0, in_b, nullptr, Act::None, 0, q);
    linear(lk, e, e, kv, k_pos, in_w, e, in_b + e, nullptr, Act::None, 0, k);
    linear(lk, e, e, kv, nullptr, in_w, 2 * e, in_b + 2 * e, nullptr, Act::None, 0, v);
    push(AttentionStep{lq, lk, e, heads, q, k, v, o});
    linear(lq, e, e, o, nullptr, wt(op, first + 2), 0, w(op, first + 3), residual, Act::None, 0, outp);
    return Status::Ok();
  }
  // x <- LN(x + ffn(x)): weights l1_w, l1_b, l2_w, l2_b at first.., LN at ln.
  void ffn_norm(const fb::Op& op, int first, int ln, int l, int e, int ff, float eps,
                const float* x, float* y) {
    float* h = scratch_floats(static_cast<size_t>(l) * ff);
    float* t2 = scratch_floats(static_cast<size_t>(l) * e);
    linear(l, ff, e, x, nullptr, wt(op, first), 0, w(op, first + 1), nullptr, Act::ReLU, 0, h);
    linear(l, e, ff, h, nullptr, wt(op, first + 2), 0, w(op, first + 3), x, Act::None, 0, t2);
    push(LayerNormStep{l, e, t2, nullptr, w(op, ln), w(op, ln + 1), eps, y});
  }
  std::string name(const fb::Op& op) const { return op.name() ? op.name()->str() : std::to_string(op_index_); }

  const Model& m_;
  const Bases& b_;
  Plan* p_;
  int stage_ = 0, op_index_ = 0;
  size_t op_scratch_ = 0;
};

Status Binder::bind(int op_index, const fb::Op& op) {
  op_index_ = op_index;
  stage_ = static_cast<int>(op.stage());
  op_scratch_ = 0;
  const int x0 = op.inputs() && op.inputs()->size() ? op.inputs()->Get(0) : -1;
  const int y0 = op.outputs()->Get(0);
  switch (op.options_type()) {
    case fb::OpOptions::Conv2dOptions: {
      const auto& o = *op.options_as_Conv2dOptions();
      GemmStep g;
      g.cin = dim(x0, 0); g.h = dim(x0, 1); g.w = dim(x0, 2);
      g.k_size = o.kernel(); g.stride = o.stride();
      const int ho = (g.h + 2 * (g.k_size / 2) - g.k_size) / g.stride + 1;
      g.out_w = (g.w + 2 * (g.k_size / 2) - g.k_size) / g.stride + 1;
      g.m = dim(wt(op, 0), 0); g.n = ho * g.out_w; g.k = g.cin * g.k_size * g.k_size;
      g.a = w(op, 0); g.a_packing = t(wt(op, 0)).packing();
      g.b_src = BSource::kIm2col; g.x = in(op, 0);
      g.bias = w(op, 1); g.residual = opt_in(op, o.has_residual(), 1);
      g.act = static_cast<Act>(o.activation()); g.slope = o.negative_slope();
      g.y = out(op); g.ys_m = g.n; g.ys_n = 1;
      push(g);
      return Status::Ok();
    }
    case fb::OpOptions::AvgPool2dOptions:
      push(AvgPoolStep{dim(x0, 0), dim(x0, 1), dim(x0, 2), in(op, 0), out(op)});
      return Status::Ok();
    case fb::OpOptions::ConcatOptions: {
      const int axis = op.options_as_ConcatOptions()->axis();
      size_t outer = 1;
      for (int d = 0; d < axis; ++d) outer *= static_cast<size_t>(dim(x0, d));
      size_t total = 0;
      for (uint32_t i = 0; i < op.inputs()->size(); ++i)
        total += detail::element_count(m_, op.inputs()->Get(i)) / outer;
      size_t col = 0;
      for (uint32_t i = 0; i < op.inputs()->size(); ++i) {
        const size_t inner = detail::element_count(m_, op.inputs()->Get(i)) / outer;
        push(Copy2DStep{out(op) + col, total * sizeof(float), in(op, static_cast<int>(i)),
                        inner * sizeof(float), inner * sizeof(float), outer});
        col += inner;
      }
      return Status::Ok();
    }
    case fb::OpOptions::ToTokensOptions:
      push(ToTokensStep{dim(x0, 0), dim(x0, 1) * dim(x0, 2), in(op, 0), out(op)});
      return Status::Ok();
    case fb::OpOptions::LinearOptions: {
      const auto& o = *op.options_as_LinearOptions();
      const int wt0 = wt(op, 0);
      linear(rows_of(x0), dim(wt0, 0), dim(wt0, 1), in(op, 0), nullptr, wt0, 0,
             o.has_bias() ? w(op, 1) : nullptr, opt_in(op, o.has_residual(), 1),
             static_cast<Act>(o.activation()), o.negative_slope(), out(op));
      return Status::Ok();
    }
    case fb::OpOptions::LayerNormOptions: {
      const auto& o = *op.options_as_LayerNormOptions();
      push(LayerNormStep{rows_of(x0), dim(x0, rank(x0) - 1), in(op, 0),
                         opt_in(op, o.has_residual(), 1), w(op, 0), w(op, 1), o.eps(), out(op)});
      return Status::Ok();
    }
    case fb::OpOptions::GroupNormOptions: {
      const auto& o = *op.options_as_GroupNormOptions();
      const bool tokens = o.layout() == fb::Layout::Tokens;
      const int rows = dim(x0, 0);
      const int cols = tokens ? dim(x0, 1) : dim(x0, 1) * dim(x0, 2);
      // tokens: x [l][c] (positions = rows); nchw: x [c][hw] (positions = cols).
      const GroupNormStep g = tokens
          ? GroupNormStep{rows, cols, o.groups(), cols, 1, in(op, 0), w(op, 0), w(op, 1), o.eps(), out(op)}
          : GroupNormStep{cols, rows, o.groups(), 1, cols, in(op, 0), w(op, 0), w(op, 1), o.eps(), out(op)};
      push(g);
      return Status::Ok();
    }
    case fb::OpOptions::MultiHeadAttentionOptions: {
      const auto& o = *op.options_as_MultiHeadAttentionOptions();
      const int kpos = o.has_q_pos() ? 3 : 2;
      return mha(op, 0, dim(x0, 0), dim(op.inputs()->Get(1), 0), o.embed_dim(), o.num_heads(),
                 in(op, 0), opt_in(op, o.has_q_pos(), 2), in(op, 1),
                 opt_in(op, o.has_k_pos(), kpos), nullptr, out(op));
    }
    case fb::OpOptions::TransformerEncoderLayerOptions: {
      // x1 = n1(x + sa(q=k=x+pos, v=x)); y = n2(x1 + ffn(x1)). The residual is added in the
      // out-projection's epilogue, so the LayerNorm steps take no second input.
      const auto& o = *op.options_as_TransformerEncoderLayerOptions();
      const int l = dim(x0, 0), e = o.d_model();
      const float* x = in(op, 0);
      const float* pos = opt_in(op, o.has_pos(), 1);
      float* t1 = scratch_floats(static_cast<size_t>(l) * e);
      float* x1 = scratch_floats(static_cast<size_t>(l) * e);
      OSMI_RETURN_IF_ERROR(mha(op, 0, l, l, e, o.nhead(), x, pos, x, pos, x, t1));
      push(LayerNormStep{l, e, t1, nullptr, w(op, 8), w(op, 9), o.eps(), x1});
      ffn_norm(op, 4, 10, l, e, o.dim_ff(), o.eps(), x1, out(op));
      return Status::Ok();
    }
    case fb::OpOptions::TransformerDecoderLayerOptions: {
      // t1 = n1(t + sa(q=k=t+qpos, v=t)); t2 = n2(t1 + ca(q=t1+qpos, k=mem+mpos, v=mem));
      // y = n3(t2 + ffn(t2)).
      const auto& o = *op.options_as_TransformerDecoderLayerOptions();
      const int lq = dim(x0, 0), lk = dim(op.inputs()->Get(1), 0), e = o.d_model();
      const float* tgt = in(op, 0);
      const float* mem = in(op, 1);
      const float* qpos = opt_in(op, o.has_query_pos(), 2);
      const float* mpos = opt_in(op, o.has_memory_pos(), o.has_query_pos() ? 3 : 2);
      float* s1 = scratch_floats(static_cast<size_t>(lq) * e);
      float* t1 = scratch_floats(static_cast<size_t>(lq) * e);
      float* s2 = scratch_floats(static_cast<size_t>(lq) * e);
      float* t2 = scratch_floats(static_cast<size_t>(lq) * e);
      OSMI_RETURN_IF_ERROR(mha(op, 0, lq, lq, e, o.nhead(), tgt, qpos, tgt, qpos, tgt, s1));
      push(LayerNormStep{lq, e, s1, nullptr, w(op, 12), w(op, 13), o.eps(), t1});
      OSMI_RETURN_IF_ERROR(mha(op, 4, lq, lk, e, o.nhead(), t1, qpos, mem, mpos, t1, s2));
      push(LayerNormStep{lq, e, s2, nullptr, w(op, 14), w(op, 15), o.eps(), t2});
      ffn_norm(op, 8, 16, lq, e, o.dim_ff(), o.eps(), t2, out(op));
      return Status::Ok();
    }
    case fb::OpOptions::SinePosEnc2DOptions: {
      const auto& o = *op.options_as_SinePosEnc2DOptions();
      push(PosEncStep{o.h(), o.w(), o.num_feats(), o.temperature(), o.scale(), o.eps(), out(op)});
      return Status::Ok();
    }
    case fb::OpOptions::SigmoidOptions:
      push(SigmoidStep{detail::element_count(m_, x0), in(op, 0), out(op)});
      return Status::Ok();
    case fb::OpOptions::MaxOverAxisOptions:
      push(MaxStep{dim(x0, 0), dim(x0, 1), op.options_as_MaxOverAxisOptions()->axis(), in(op, 0), out(op)});
      return Status::Ok();
    case fb::OpOptions::FillOptions:
      push(FillStep{detail::element_count(m_, y0), op.options_as_FillOptions()->value(), out(op)});
      return Status::Ok();
    case fb::OpOptions::SinkhornOptions: {
      const auto& o = *op.options_as_SinkhornOptions();
      const int n1 = dim(x0, 0), n2 = dim(op.inputs()->Get(1), 0);
      // cost [n1][n2] | f [n1] | g [n2] | col [n2], float64 (spec §11).
      const size_t doubles = static_cast<size_t>(n1) * n2 + n1 + 2 * static_cast<size_t>(n2);
      double* sc = reinterpret_cast<double*>(scratch_floats(2 * doubles));
      push(SinkhornStep{n1, n2, in(op, 0), in(op, 1), o.reg(), o.max_iter(), o.tol(), sc, out(op)});
      return Status::Ok();
    }
    case fb::OpOptions::NONE: break;
  }
  return Status(StatusCode::kInternal, "op '" + name(op) + "' has no type");
}

}  // namespace

Status build_plan(const Model& model, const Bases& bases, Plan* plan) {
  *plan = Plan{};
  Binder binder(model, bases, plan);
  const auto* ops = model.graph().ops();
  if (ops) {
    for (uint32_t i = 0; i < ops->size(); ++i)
      OSMI_RETURN_IF_ERROR(binder.bind(static_cast<int>(i), *ops->Get(i)));
  }
  for (const Step& s : plan->steps) {
    if (const auto* g = std::get_if<GemmStep>(&s.args); g && !launch_fits(gemm_launch(g->m, g->n))) {
      return Status(StatusCode::kUnimplemented,
                    "op " + std::to_string(s.op) + ": GEMM of " + std::to_string(g->m) +
                        " rows exceeds the CUDA grid limit");
    }
  }
  const auto* tensors = model.graph().tensors();
  auto io = [&](const flatbuffers::Vector<int32_t>* idx, std::vector<IoCopy>* outv) {
    if (!idx) return;
    for (int32_t i : *idx) {
      const fb::Tensor& t = *tensors->Get(i);
      outv->push_back(IoCopy{static_cast<size_t>(t.offset()), static_cast<size_t>(t.size())});
    }
  };
  io(model.graph().inputs(), &plan->inputs);
  io(model.graph().outputs(), &plan->outputs);
  return Status::Ok();
}

std::vector<StageMark> stage_marks(const Plan& plan) {
  std::vector<StageMark> marks;
  for (size_t i = 0; i < plan.steps.size(); ++i)
    if (marks.empty() || marks.back().stage != plan.steps[i].stage)
      marks.push_back(StageMark{i, plan.steps[i].stage});
  return marks;
}

std::vector<std::pair<uintptr_t, size_t>> pinned_page_ranges(uintptr_t host_base,
                                                             const std::vector<IoCopy>& copies,
                                                             size_t page_bytes) {
  std::vector<std::pair<uintptr_t, uintptr_t>> spans;  // [begin, end)
  for (const IoCopy& c : copies) {
    if (c.bytes == 0) continue;
    const uintptr_t b = (host_base + c.offset) / page_bytes * page_bytes;
    const uintptr_t e = (host_base + c.offset + c.bytes + page_bytes - 1) / page_bytes * page_bytes;
    spans.emplace_back(b, e);
  }
  std::sort(spans.begin(), spans.end());
  std::vector<std::pair<uintptr_t, size_t>> out;
  for (const auto& s : spans) {
    if (!out.empty() && s.first <= out.back().first + out.back().second) {
      const uintptr_t end = std::max<uintptr_t>(out.back().first + out.back().second, s.second);
      out.back().second = end - out.back().first;
    } else {
      out.emplace_back(s.first, s.second - s.first);
    }
  }
  return out;
}

}  // namespace osmi::cuda
