// CPU backend. prepare() turns each verified op into a step holding its kernel's complete
// argument list (pointers into the arena, the mapped weights and any session-owned buffers), so
// run() is a loop of std::visit calls: no lookups, no allocation.
//
// Optimized mode (default): Conv2d, Linear, LayerNorm, GroupNorm, MHA and the transformer layers
// run on the packed SIMD kernels (kernels/gemm.h, conv.h, attention.h, transformer.h, norm.h)
// over the Session's ThreadPool; the small remaining ops (pooling, concat, layout, positional
// encoding, sigmoid, max, fill) on the reference kernels; Sinkhorn on the SIMD sinkhorn_points. Weights stored in the layout
// a kernel reads (Tensor.packing) are used in place from the mapping; a row-major weight that a
// packed kernel reads is packed once here into session-owned memory (a file converted before
// packing existed, or a test model). An MHA / transformer layer whose width is not a multiple of
// 16 cannot use mha_packed (panel slicing) and runs on the reference kernel.
// Reference mode (SessionOptions::reference_kernels): every op on the scalar reference kernels,
// single-threaded; packed weights are unpacked once here into session-owned memory.
//
// Scratch: the file plans each op's scratch for the reference kernel and the packed one at one
// thread. Where an op needs more at the Session's thread count (the packed kernels keep one
// slice per thread), or needs scratch the file has none for (GroupNorm tokens), the op uses one
// session-owned buffer sized for the largest such need, allocated here; ops run one at a time,
// so they share it.
#include <algorithm>
#include <chrono>
#include <cstring>
#include <functional>
#include <map>
#include <new>
#include <string>
#include <variant>
#include <vector>

#include "backend.h"
#include "branch_plan.h"
#include "converted_weights.h"
#include "model_checks.h"
#include "osmi/format.h"
#include "osmi/kernels/attention.h"
#include "osmi/kernels/conv.h"
#include "osmi/kernels/conv_winograd.h"
#include "osmi/kernels/gemm.h"
#include "osmi/kernels/norm.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/sinkhorn.h"
#include "osmi/kernels/thread_pool.h"
#include "osmi/kernels/transformer.h"

namespace osmi::detail {
namespace {

namespace k = osmi::kernels;
using k::ThreadPool;

// ---- reference steps ----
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
// simd: optimized mode's sinkhorn_points, else sinkhorn_points_ref. scratch holds doubles; it is a
// float* so the shared session buffer can be patched in like the other steps' scratch.
struct SinkhornStep { int n1, n2; const float *src, *dst; double reg; int max_iter; double tol; bool simd; float* scratch; float* cost; };
// ---- optimized steps (pool from the backend) ----
// wino: conv2d_winograd (3x3 stride 1 or 2, w in that stride's Winograd layout), else conv2d_packed.
struct PConvStep { k::Conv2dShape s; const float *x, *w, *b, *res; k::Act act; float slope; float *y, *scratch; bool wino; k::WinoTile tile; };
struct PLinearStep { int m, n, kk; const float *x, *w; k::GemmEpilogue ep; float* y; };
struct PLayerNormStep { int m, n; const float *x, *res, *gamma, *beta; float eps; float* y; };
struct PGroupNormStep { bool tokens; int rows, cols, groups; const float *x, *gamma, *beta; float eps; float *y, *scratch; };
struct PMhaStep { k::MhaShape s; k::MhaPackedWeights w; const float *q, *qpos, *kv, *kpos; float *out, *scratch; };
struct PEncoderStep { int l, e, heads, ff; float eps; k::EncoderLayerPacked w; const float *x, *pos; float *y, *scratch; };
struct PDecoderStep { int lq, lk, e, heads, ff; float eps; k::DecoderLayerPacked w; const float *tgt, *mem, *qpos, *mpos; float *y, *scratch; };

using StepArgs = std::variant<ConvStep, AvgPoolStep, ConcatStep, ToTokensStep, LinearStep,
                              LayerNormStep, GroupNormStep, MhaStep, EncoderStep, DecoderStep,
                              PosEncStep, SigmoidStep, MaxStep, FillStep, SinkhornStep,
                              PConvStep, PLinearStep, PLayerNormStep, PGroupNormStep, PMhaStep,
                              PEncoderStep, PDecoderStep>;
struct Step {
  StepArgs args;
  int stage;
  // Scratch is a session-owned buffer (patched after binding): -1 none, 0 the one shared by
  // the ops that run one at a time, 1 + b the one of concurrent branch b (ops of one branch
  // run one at a time, the two branches side by side).
  int extra_slot;
};

void execute(const ConvStep& a, ThreadPool*) { k::conv2d_ref(a.s, a.x, a.w, a.b, a.res, a.act, a.slope, a.y); }
void execute(const AvgPoolStep& a, ThreadPool*) { k::avgpool2x2_ref(a.c, a.h, a.w, a.x, a.y); }
void execute(const ConcatStep& a, ThreadPool*) {
  k::concat_ref(static_cast<int>(a.xs.size()), a.xs.data(), a.inner.data(), a.outer, a.y);
}
void execute(const ToTokensStep& a, ThreadPool*) { k::nchw_to_tokens_ref(a.c, a.hw, a.x, a.y); }
void execute(const LinearStep& a, ThreadPool*) { k::linear_ref(a.m, a.kk, a.n, a.x, a.w, a.b, a.res, a.act, a.slope, a.y); }
void execute(const LayerNormStep& a, ThreadPool*) { k::layernorm_ref(a.m, a.n, a.x, a.res, a.gamma, a.beta, a.eps, a.y); }
void execute(const GroupNormStep& a, ThreadPool*) {
  if (a.tokens) k::groupnorm_tokens_ref(a.rows, a.cols, a.groups, a.x, a.gamma, a.beta, a.eps, a.y);
  else k::groupnorm_nchw_ref(a.rows, a.cols, a.groups, a.x, a.gamma, a.beta, a.eps, a.y);
}
void execute(const MhaStep& a, ThreadPool*) { k::mha_ref(a.s, a.w, a.q, a.qpos, a.kv, a.kpos, a.out, a.scratch); }
void execute(const EncoderStep& a, ThreadPool*) { k::encoder_layer_ref(a.l, a.e, a.heads, a.ff, a.eps, a.w, a.x, a.pos, a.y, a.scratch); }
void execute(const DecoderStep& a, ThreadPool*) {
  k::decoder_layer_ref(a.lq, a.lk, a.e, a.heads, a.ff, a.eps, a.w, a.tgt, a.mem, a.qpos, a.mpos, a.y, a.scratch);
}
void execute(const PosEncStep& a, ThreadPool*) { k::sine_posenc2d_ref(a.h, a.w, a.feats, a.temperature, a.scale, a.eps, a.p); }
void execute(const SigmoidStep& a, ThreadPool*) { k::sigmoid_ref(a.n, a.x, a.y); }
void execute(const MaxStep& a, ThreadPool*) { k::max_over_axis_ref(a.rows, a.cols, a.axis, a.x, a.y); }
void execute(const FillStep& a, ThreadPool*) {
  for (size_t i = 0; i < a.n; ++i) a.y[i] = a.value;
}
// The Sinkhorn kernels work in float64 (spec §11); the point sets are widened into the scratch
// first. Reference mode runs sinkhorn_points_ref, optimized mode the SIMD sinkhorn_points (same
// schedule and stopping rule; rounding differences only, sinkhorn.h).
void execute(const SinkhornStep& a, ThreadPool*) {
  double* src = reinterpret_cast<double*>(a.scratch);
  double* dst = src + 2 * static_cast<size_t>(a.n1);
  double* rest = dst + 2 * static_cast<size_t>(a.n2);
  for (int i = 0; i < 2 * a.n1; ++i) src[i] = a.src[i];
  for (int i = 0; i < 2 * a.n2; ++i) dst[i] = a.dst[i];
  const k::SinkhornResult r =
      a.simd ? k::sinkhorn_points(a.n1, src, a.n2, dst, a.reg, a.max_iter, a.tol, rest)
             : k::sinkhorn_points_ref(a.n1, src, a.n2, dst, a.reg, a.max_iter, a.tol, rest);
  a.cost[0] = static_cast<float>(r.cost);
}
void execute(const PConvStep& a, ThreadPool* pool) {
  if (a.wino) k::conv2d_winograd(a.s, a.x, a.w, a.b, a.res, a.act, a.slope, a.y, a.scratch, pool, a.tile);
  else k::conv2d_packed(a.s, a.x, a.w, a.b, a.res, a.act, a.slope, a.y, a.scratch, pool);
}
void execute(const PLinearStep& a, ThreadPool* pool) {
  k::gemm_packed(a.m, a.n, a.kk, a.x, a.kk, a.w, a.y, a.n, a.ep, pool);
}
void execute(const PLayerNormStep& a, ThreadPool* pool) {
  k::layernorm(a.m, a.n, a.x, a.res, a.gamma, a.beta, a.eps, a.y, pool);
}
void execute(const PGroupNormStep& a, ThreadPool*) {
  if (a.tokens) k::groupnorm_tokens(a.rows, a.cols, a.groups, a.x, a.gamma, a.beta, a.eps, a.y, a.scratch);
  else k::groupnorm_nchw(a.rows, a.cols, a.groups, a.x, a.gamma, a.beta, a.eps, a.y);
}
void execute(const PMhaStep& a, ThreadPool* pool) {
  k::mha_packed(a.s, a.w, a.q, a.qpos, a.kv, a.kpos, nullptr, a.out, a.scratch, pool);
}
void execute(const PEncoderStep& a, ThreadPool* pool) {
  k::encoder_layer_packed(a.l, a.e, a.heads, a.ff, a.eps, a.w, a.x, a.pos, a.y, a.scratch, pool);
}
void execute(const PDecoderStep& a, ThreadPool* pool) {
  k::decoder_layer_packed(a.lq, a.lk, a.e, a.heads, a.ff, a.eps, a.w, a.tgt, a.mem, a.qpos,
                          a.mpos, a.y, a.scratch, pool);
}

// Layout conversions (the inverse of kernels::pack_weight_nk / pack_conv_weight; format.h).
void unpack_gemm_panel16(size_t rows, size_t per_row, const float* packed, float* w) {
  for (size_t r = 0; r < rows; ++r)
    for (size_t kk = 0; kk < per_row; ++kk)
      w[r * per_row + kk] = packed[(r / 16) * 16 * per_row + kk * 16 + r % 16];
}
void unpack_conv_tile12(size_t rows, size_t per_row, const float* packed, float* w) {
  for (size_t r = 0; r < rows; ++r)
    for (size_t kk = 0; kk < per_row; ++kk)
      w[r * per_row + kk] = packed[((r / 12) * per_row + kk) * 12 + r % 12];
}

// Session-owned scratch, 64-byte aligned (converted weights: converted_weights.h).
struct Floats {
  float* p = nullptr;
  size_t n = 0;
  Floats() = default;
  explicit Floats(size_t count) : n(count) {
    p = static_cast<float*>(::operator new(std::max<size_t>(count, 1) * sizeof(float),
                                           std::align_val_t(64)));
  }
  Floats(Floats&& o) noexcept : p(o.p), n(o.n) { o.p = nullptr; o.n = 0; }
  Floats& operator=(Floats&& o) noexcept {
    std::swap(p, o.p);
    std::swap(n, o.n);
    return *this;
  }
  ~Floats() { if (p) ::operator delete(p, std::align_val_t(64)); }
};

// kWinograd: conv_winograd.h's U matrices (16/9 of the weight's size): a Conv2d's third weight
// when the file has them (osmi-convert --winograd-weights, used in place), else converted here
// from its first. kUnread: a weight the bound kernel does not read (a Conv2d's weight 0 when its
// stored U is read; its U when the conv runs another kernel), so it is neither converted nor viewed.
// kWinogradS2: the stride-2 transform's 25 planes (25/9 of the weight), the same way;
// kWinogradF4: F(4x4, 3x3)'s 36 planes (4x the weight), where conv_winograd_tile picks it.
enum class Layout { kPlain, kGemm, kConv, kWinograd, kWinogradS2, kWinogradF4, kUnread };
bool is_winograd(Layout l) { return l == Layout::kWinograd || l == Layout::kWinogradS2 || l == Layout::kWinogradF4; }
k::WinoTile tile_of(Layout l) { return l == Layout::kWinogradF4 ? k::WinoTile::k4x4 : k::WinoTile::k2x2; }

class CpuBackend final : public Backend {
 public:
  Status prepare(const Model& model, unsigned char* arena, const BackendOptions& options) override;
  Status run(RunStats* stats) override;
  size_t extra_scratch_bytes() const override {
    size_t b = 0;
    for (const Floats& e : extra_) b += e.n * sizeof(float);
    return b;
  }
  bool concurrent_branches() const override { return branches_.ok; }
  size_t converted_weight_bytes() const override {
    size_t b = 0;
    for (const auto& kv : converted_) b += kv.second->bytes();
    return b;
  }
  size_t shared_converted_weight_bytes() const override {
    size_t b = 0;
    for (const auto& kv : converted_)
      if (kv.second.use_count() > 1) b += kv.second->bytes();
    return b;
  }
  std::vector<std::pair<size_t, size_t>> mapped_weight_ranges(const Model& model) const override;
  std::vector<std::pair<void*, size_t>> scratch_regions() const override {
    std::vector<std::pair<void*, size_t>> r;
    for (const Floats& e : extra_)
      if (e.n) r.emplace_back(e.p, e.n * sizeof(float));
    return r;
  }
  Status lock_converted_weights() override {
    for (const auto& kv : converted_) {
      OSMI_RETURN_IF_ERROR(kv.second->lock());
      locked_.push_back(kv.second.get());
    }
    return Status::Ok();
  }
  void unlock_converted_weights() override {
    for (detail::WeightBuffer* b : locked_) b->unlock();
    locked_.clear();
  }

 private:
  Step bind(const fb::Op& op);
  Step bind_reference(const fb::Op& op) const;
  const float* in(const fb::Op& op, int i) const {
    const int t = op.inputs()->Get(i);
    if (model_->graph().tensors()->Get(t)->kind() == fb::TensorKind::Weight) mark_mapped_read(t);
    return input_data(*model_, arena_, t);
  }
  // Weights the bound steps read from the mapped file (view in place, or a Weight op input);
  // prepare sized mapped_read_ to the tensor count before binding.
  void mark_mapped_read(int tensor) const { mapped_read_[static_cast<size_t>(tensor)] = 1; }
  const float* opt_in(const fb::Op& op, bool present, int i) const { return present ? in(op, i) : nullptr; }
  float* out(const fb::Op& op) const { return arena_data(*model_, arena_, op.outputs()->Get(0)); }
  float* scratch(const fb::Op& op) const { return arena_data(*model_, arena_, op.scratch()); }
  // Weight slot i of op as row-major / GemmPanel16 / ConvRowTile12 (converted once if needed).
  const float* w(const fb::Op& op, int i) const { return view(op.weights()->Get(i), Layout::kPlain); }
  const float* wg(const fb::Op& op, int i) { return view(op.weights()->Get(i), Layout::kGemm); }
  const float* view(int tensor, Layout layout) const;
  // The one decision of which conv kernel runs: convert_weights (weight layout) and bind (kernel,
  // scratch) both ask here, so they cannot disagree.
  bool runs_winograd(const k::Conv2dShape& s) const { return winograd_ && k::conv_winograd_pays(s); }
  // Which weight a packed Conv2d reads and in what layout: the file's U (slot 2) when it runs as
  // Winograd and the file stores one, else weight 0, converted. Asked by both as well.
  struct ConvWeight {
    int slot;
    Layout layout;
  };
  ConvWeight conv_weight(const fb::Op& op) const;
  // Scratch of `floats` for an optimized step: the file's if large enough, else the
  // session-owned buffer of the op's slot (pointer patched after binding; *extra = the slot).
  float* opt_scratch(const fb::Op& op, size_t floats, int* extra) {
    if (op.scratch() >= 0 && model_->graph().tensors()->Get(op.scratch())->size() >= floats * sizeof(float)) {
      return scratch(op);
    }
    *extra = slot_;
    extra_need_[slot_] = std::max(extra_need_[slot_], floats);
    return nullptr;
  }
  k::MhaWeights mha_w(const fb::Op& op, int first) const {
    return {w(op, first), w(op, first + 1), w(op, first + 2), w(op, first + 3)};
  }
  k::FfnNormWeights ffn_w(const fb::Op& op, int first) const {
    return {w(op, first), w(op, first + 1), w(op, first + 2), w(op, first + 3)};
  }
  k::LnWeights ln_w(const fb::Op& op, int first) const { return {w(op, first), w(op, first + 1)}; }
  k::MhaPackedWeights mha_p(const fb::Op& op, int first) {
    return {wg(op, first), w(op, first + 1), wg(op, first + 2), w(op, first + 3)};
  }
  k::FfnPackedWeights ffn_p(const fb::Op& op, int first) {
    return {wg(op, first), w(op, first + 1), wg(op, first + 2), w(op, first + 3)};
  }
  Status convert_weights(const fb::Op& op, bool reference);
  Status convert(int tensor, Layout layout);

  Status bind_all(const BackendOptions& options);
  void run_branch(int b, RunStats* stats);

  const Model* model_ = nullptr;
  unsigned char* arena_ = nullptr;
  ThreadPool* pool_ = nullptr;
  int threads_ = 1;       // threads the current op is bound for
  int slot_ = 0;          // extra-scratch slot of the op being bound (Step::extra_slot)
  bool winograd_ = true;  // BackendOptions::winograd_convs, optimized mode
  BranchRanges branches_; // ok: the two DarkNets run side by side, one thread each
  double branch_ms_[2] = {0, 0};
  std::vector<Step> steps_;
  std::map<std::pair<int, Layout>, std::shared_ptr<detail::WeightBuffer>> converted_;
  std::vector<detail::WeightBuffer*> locked_;  // lock_converted_weights, in converted_'s order
  mutable std::vector<char> mapped_read_;  // per tensor: a bound step reads it in the file (bind)
  size_t extra_need_[3] = {0, 0, 0};
  Floats extra_[3];
};

uint32_t packing_of(Layout l) {
  switch (l) {
    case Layout::kGemm: return format::kPackingGemmPanel16;
    case Layout::kConv: return format::kPackingConvRowTile12;
    case Layout::kWinograd: return format::kPackingWinogradF2x3;
    case Layout::kWinogradS2: return format::kPackingWinogradF2x3S2;
    case Layout::kWinogradF4: return format::kPackingWinogradF4x3;
    case Layout::kPlain:
    case Layout::kUnread: break;
  }
  return format::kPackingRowMajor;
}

const float* CpuBackend::view(int tensor, Layout layout) const {
  const fb::Tensor& t = *model_->graph().tensors()->Get(tensor);
  if (t.packing() == packing_of(layout)) {
    mark_mapped_read(tensor);
    return weight_data(*model_, tensor);
  }
  auto it = converted_.find({tensor, layout});
  return it == converted_.end() ? nullptr : it->second->data();  // convert_weights ran first
}

Status CpuBackend::convert(int tensor, Layout layout) {
  const fb::Tensor& t = *model_->graph().tensors()->Get(tensor);
  if (t.packing() == packing_of(layout) || converted_.count({tensor, layout})) return Status::Ok();
  const size_t rows = static_cast<size_t>(t.shape()->Get(0));
  const size_t per_row = element_count(*model_, tensor) / rows;
  const float* src = weight_data(*model_, tensor);
  size_t floats = 0;
  std::function<void(float*)> fill;
  if (layout == Layout::kPlain) {
    floats = rows * per_row;
    if (t.packing() == format::kPackingGemmPanel16)
      fill = [=](float* d) { unpack_gemm_panel16(rows, per_row, src, d); };
    else
      fill = [=](float* d) { unpack_conv_tile12(rows, per_row, src, d); };
  } else if (is_winograd(layout)) {
    // U = G g Gᵀ from the file's 12-row-tile or row-major [cout][cin][3][3] layout (the
    // transform depends on the stride and tile only, not on the image size).
    const int cin = static_cast<int>(t.shape()->Get(1));
    const k::Conv2dShape cs{cin, 1, 1, static_cast<int>(rows), 3, layout == Layout::kWinogradS2 ? 2 : 1};
    const k::WinoTile tile = tile_of(layout);
    floats = k::conv_winograd_weight_floats(cs, tile);
    ThreadPool* pool = pool_;
    if (t.packing() == format::kPackingConvRowTile12) {
      fill = [=](float* d) { k::pack_conv_weight_winograd_from_tiles(cs, src, d, pool, tile); };
    } else if (t.packing() == format::kPackingRowMajor) {
      fill = [=](float* d) { k::pack_conv_weight_winograd(cs, src, d, pool, tile); };
    } else {
      return Status(StatusCode::kInternal, "weight '" + t.name()->str() + "' has packing " +
                                               std::to_string(t.packing()) + ", cannot transform");
    }
  } else if (t.packing() != format::kPackingRowMajor) {  // check_op rules this out; keep it explicit
    return Status(StatusCode::kInternal, "weight '" + t.name()->str() + "' has packing " +
                                             std::to_string(t.packing()) + ", cannot repack");
  } else if (layout == Layout::kGemm) {
    floats = k::packed_weight_floats(static_cast<int>(rows), static_cast<int>(per_row));
    fill = [=](float* d) { k::pack_weight_nk(static_cast<int>(rows), static_cast<int>(per_row), src, d); };
  } else {
    const int kk = static_cast<int>(t.shape()->Get(2));
    const k::Conv2dShape cs{static_cast<int>(t.shape()->Get(1)), 1, 1, static_cast<int>(rows), kk, 1};
    floats = k::conv_weight_floats(cs);
    fill = [=](float* d) { k::pack_conv_weight(cs, src, d); };
  }
  // Shared with the model's other live Sessions: the same tensor in the same layout is the same
  // bits whatever the ISA or thread count.
  converted_.emplace(std::make_pair(tensor, layout), detail::converted_weight_cache(*model_).get(
                                                         tensor, static_cast<int>(layout), floats, fill));
  return Status::Ok();
}

int dim_of(const Model& m, int tensor, int axis) {
  return static_cast<int>(m.graph().tensors()->Get(tensor)->shape()->Get(axis));
}

// A Conv2d op's shape: input [cin][h][w], weight [cout][...], kernel and stride from its options.
k::Conv2dShape conv_shape(const Model& m, const fb::Op& op) {
  const auto& o = *op.options_as_Conv2dOptions();
  const int x0 = op.inputs()->Get(0);
  return {dim_of(m, x0, 0), dim_of(m, x0, 1), dim_of(m, x0, 2), dim_of(m, op.weights()->Get(0), 0),
          o.kernel(), o.stride()};
}

CpuBackend::ConvWeight CpuBackend::conv_weight(const fb::Op& op) const {
  const k::Conv2dShape s = conv_shape(*model_, op);
  if (!runs_winograd(s)) return {0, Layout::kConv};
  if (s.stride == 2) return {op.weights()->size() == 3 ? 2 : 0, Layout::kWinogradS2};
  // Stride 1: the file's U in its own tile (check_conv admitted F(2x2) or F(4x4)), else the tile
  // conv_winograd_tile picks for this feature map, converted.
  if (op.weights()->size() == 3) {
    const uint32_t p = model_->graph().tensors()->Get(op.weights()->Get(2))->packing();
    return {2, p == format::kPackingWinogradF4x3 ? Layout::kWinogradF4 : Layout::kWinograd};
  }
  return {0, k::conv_winograd_tile(s) == k::WinoTile::k4x4 ? Layout::kWinogradF4 : Layout::kWinograd};
}

// Which ops run on packed kernels in optimized mode.
bool runs_packed(const Model& m, const fb::Op& op) {
  switch (op.options_type()) {
    case fb::OpOptions::Conv2dOptions:
    case fb::OpOptions::LinearOptions:
    case fb::OpOptions::LayerNormOptions:
    case fb::OpOptions::GroupNormOptions:
      return true;
    case fb::OpOptions::MultiHeadAttentionOptions:
      return op.options_as_MultiHeadAttentionOptions()->embed_dim() % k::kGemmNr == 0;
    case fb::OpOptions::TransformerEncoderLayerOptions:
      return op.options_as_TransformerEncoderLayerOptions()->d_model() % k::kGemmNr == 0;
    case fb::OpOptions::TransformerDecoderLayerOptions:
      return op.options_as_TransformerDecoderLayerOptions()->d_model() % k::kGemmNr == 0;
    case fb::OpOptions::SinkhornOptions:
      return true;
    default:
      (void)m;
      return false;
  }
}

Status CpuBackend::convert_weights(const fb::Op& op, bool reference) {
  const int n = op.weights() ? static_cast<int>(op.weights()->size()) : 0;
  std::vector<Layout> layout(static_cast<size_t>(n), Layout::kPlain);
  const bool conv = op.options_type() == fb::OpOptions::Conv2dOptions;
  if (conv && n == 3) layout[2] = Layout::kUnread;  // a stored U is read only by the Winograd path
  if (!reference && runs_packed(*model_, op)) {
    switch (op.options_type()) {
      case fb::OpOptions::Conv2dOptions: {
        const ConvWeight cw = conv_weight(op);
        if (cw.slot != 0) layout[0] = Layout::kUnread;
        layout[static_cast<size_t>(cw.slot)] = cw.layout;
        break;
      }
      case fb::OpOptions::LinearOptions: layout[0] = Layout::kGemm; break;
      case fb::OpOptions::MultiHeadAttentionOptions:
      case fb::OpOptions::TransformerEncoderLayerOptions:
      case fb::OpOptions::TransformerDecoderLayerOptions:
        for (int i : {0, 2, 4, 6, 8, 10})
          if (i < n && (op.options_type() != fb::OpOptions::MultiHeadAttentionOptions || i < 4) &&
              (op.options_type() != fb::OpOptions::TransformerEncoderLayerOptions || i < 8))
            layout[static_cast<size_t>(i)] = Layout::kGemm;
        break;
      default: break;
    }
  }
  for (int i = 0; i < n; ++i)
    if (layout[static_cast<size_t>(i)] != Layout::kUnread)
      OSMI_RETURN_IF_ERROR(convert(op.weights()->Get(i), layout[static_cast<size_t>(i)]));
  return Status::Ok();
}

// Rows of a [..., n] tensor viewed as a matrix.
int rows_of(const Model& m, int tensor) {
  const auto* shape = m.graph().tensors()->Get(tensor)->shape();
  const int n = static_cast<int>(shape->Get(shape->size() - 1));
  return static_cast<int>(element_count(m, tensor) / static_cast<size_t>(n));
}

Step CpuBackend::bind_reference(const fb::Op& op) const {
  const Model& m = *model_;
  const int x0 = op.inputs() && op.inputs()->size() ? op.inputs()->Get(0) : -1;
  const int y0 = op.outputs()->Get(0);
  const int stage = static_cast<int>(op.stage());
  auto step = [&](StepArgs a) { return Step{std::move(a), stage, -1}; };
  const auto dim = [&](int t, int axis) { return dim_of(m, t, axis); };
  switch (op.options_type()) {
    case fb::OpOptions::Conv2dOptions: {
      const auto& o = *op.options_as_Conv2dOptions();
      const k::Conv2dShape s = conv_shape(m, op);
      return step(ConvStep{s, in(op, 0), w(op, 0), w(op, 1), opt_in(op, o.has_residual(), 1),
                           static_cast<k::Act>(o.activation()), o.negative_slope(), out(op)});
    }
    case fb::OpOptions::AvgPool2dOptions:
      return step(AvgPoolStep{dim(x0, 0), dim(x0, 1), dim(x0, 2), in(op, 0), out(op)});
    case fb::OpOptions::ConcatOptions: {
      const int axis = op.options_as_ConcatOptions()->axis();
      ConcatStep c{{}, {}, 1, out(op)};
      for (int d = 0; d < axis; ++d) c.outer *= static_cast<size_t>(dim(x0, d));
      for (uint32_t i = 0; i < op.inputs()->size(); ++i) {
        c.xs.push_back(in(op, static_cast<int>(i)));
        c.inner.push_back(element_count(m, op.inputs()->Get(i)) / c.outer);
      }
      return step(std::move(c));
    }
    case fb::OpOptions::ToTokensOptions:
      return step(ToTokensStep{dim(x0, 0), dim(x0, 1) * dim(x0, 2), in(op, 0), out(op)});
    case fb::OpOptions::LinearOptions: {
      const auto& o = *op.options_as_LinearOptions();
      const int wt = op.weights()->Get(0);
      return step(LinearStep{rows_of(m, x0), dim(wt, 1), dim(wt, 0), in(op, 0), w(op, 0),
                             o.has_bias() ? w(op, 1) : nullptr, opt_in(op, o.has_residual(), 1),
                             static_cast<k::Act>(o.activation()), o.negative_slope(), out(op)});
    }
    case fb::OpOptions::LayerNormOptions: {
      const auto& o = *op.options_as_LayerNormOptions();
      const int r = static_cast<int>(m.graph().tensors()->Get(x0)->shape()->size());
      return step(LayerNormStep{rows_of(m, x0), dim(x0, r - 1), in(op, 0),
                                opt_in(op, o.has_residual(), 1), w(op, 0), w(op, 1), o.eps(), out(op)});
    }
    case fb::OpOptions::GroupNormOptions: {
      const auto& o = *op.options_as_GroupNormOptions();
      const bool tokens = o.layout() == fb::Layout::Tokens;
      const int rows = dim(x0, 0);
      const int cols = tokens ? dim(x0, 1) : dim(x0, 1) * dim(x0, 2);
      return step(GroupNormStep{tokens, rows, cols, o.groups(), in(op, 0), w(op, 0), w(op, 1), o.eps(), out(op)});
    }
    case fb::OpOptions::MultiHeadAttentionOptions: {
      const auto& o = *op.options_as_MultiHeadAttentionOptions();
      const int kpos = o.has_q_pos() ? 3 : 2;
      return step(MhaStep{{dim(x0, 0), dim(op.inputs()->Get(1), 0), o.embed_dim(), o.num_heads()},
                          mha_w(op, 0), in(op, 0), opt_in(op, o.has_q_pos(), 2), in(op, 1),
                          opt_in(op, o.has_k_pos(), kpos), out(op), scratch(op)});
    }
    case fb::OpOptions::TransformerEncoderLayerOptions: {
      const auto& o = *op.options_as_TransformerEncoderLayerOptions();
      const k::EncoderLayerWeights wts{mha_w(op, 0), ffn_w(op, 4), ln_w(op, 8), ln_w(op, 10)};
      return step(EncoderStep{dim(x0, 0), o.d_model(), o.nhead(), o.dim_ff(), o.eps(), wts,
                              in(op, 0), opt_in(op, o.has_pos(), 1), out(op), scratch(op)});
    }
    case fb::OpOptions::TransformerDecoderLayerOptions: {
      const auto& o = *op.options_as_TransformerDecoderLayerOptions();
      const k::DecoderLayerWeights wts{mha_w(op, 0), mha_w(op, 4), ffn_w(op, 8),
                                       ln_w(op, 12), ln_w(op, 14), ln_w(op, 16)};
      const int mpos = o.has_query_pos() ? 3 : 2;
      return step(DecoderStep{dim(x0, 0), dim(op.inputs()->Get(1), 0), o.d_model(), o.nhead(),
                              o.dim_ff(), o.eps(), wts, in(op, 0), in(op, 1),
                              opt_in(op, o.has_query_pos(), 2), opt_in(op, o.has_memory_pos(), mpos),
                              out(op), scratch(op)});
    }
    case fb::OpOptions::SinePosEnc2DOptions: {
      const auto& o = *op.options_as_SinePosEnc2DOptions();
      return step(PosEncStep{o.h(), o.w(), o.num_feats(), o.temperature(), o.scale(), o.eps(), out(op)});
    }
    case fb::OpOptions::SigmoidOptions:
      return step(SigmoidStep{element_count(m, x0), in(op, 0), out(op)});
    case fb::OpOptions::MaxOverAxisOptions:
      return step(MaxStep{dim(x0, 0), dim(x0, 1), op.options_as_MaxOverAxisOptions()->axis(),
                          in(op, 0), out(op)});
    case fb::OpOptions::FillOptions:
      return step(FillStep{element_count(m, y0), op.options_as_FillOptions()->value(), out(op)});
    case fb::OpOptions::SinkhornOptions: {
      const auto& o = *op.options_as_SinkhornOptions();
      return step(SinkhornStep{dim(x0, 0), dim(op.inputs()->Get(1), 0), in(op, 0), in(op, 1),
                               o.reg(), o.max_iter(), o.tol(), false, scratch(op), out(op)});
    }
    case fb::OpOptions::NONE: break;
  }
  return step(FillStep{0, 0.0f, nullptr});  // unreachable: check_op rejected every other type
}

Step CpuBackend::bind(const fb::Op& op) {
  const Model& m = *model_;
  if (!runs_packed(m, op)) return bind_reference(op);
  const int x0 = op.inputs()->Get(0);
  const int stage = static_cast<int>(op.stage());
  const auto dim = [&](int t, int axis) { return dim_of(m, t, axis); };
  int extra = -1;
  switch (op.options_type()) {
    case fb::OpOptions::Conv2dOptions: {
      const auto& o = *op.options_as_Conv2dOptions();
      const k::Conv2dShape s = conv_shape(m, op);
      const ConvWeight cw = conv_weight(op);
      const bool wino = is_winograd(cw.layout);
      const k::WinoTile tile = tile_of(cw.layout);
      float* sc = opt_scratch(op, wino ? k::conv2d_winograd_scratch_floats(s, threads_, tile)
                                       : k::conv2d_scratch_floats(s, threads_), &extra);
      return Step{PConvStep{s, in(op, 0), view(op.weights()->Get(cw.slot), cw.layout), w(op, 1),
                            opt_in(op, o.has_residual(), 1), static_cast<k::Act>(o.activation()),
                            o.negative_slope(), out(op), sc, wino, tile},
                  stage, extra};
    }
    case fb::OpOptions::LinearOptions: {
      const auto& o = *op.options_as_LinearOptions();
      const int wt = op.weights()->Get(0);
      k::GemmEpilogue ep;
      ep.bias = o.has_bias() ? w(op, 1) : nullptr;
      ep.residual = opt_in(op, o.has_residual(), 1);
      ep.ldr = dim(wt, 0);
      ep.act = static_cast<k::Act>(o.activation());
      ep.slope = o.negative_slope();
      return Step{PLinearStep{rows_of(m, x0), dim(wt, 0), dim(wt, 1), in(op, 0), wg(op, 0), ep,
                              out(op)},
                  stage, -1};
    }
    case fb::OpOptions::LayerNormOptions: {
      const auto& o = *op.options_as_LayerNormOptions();
      const int r = static_cast<int>(m.graph().tensors()->Get(x0)->shape()->size());
      return Step{PLayerNormStep{rows_of(m, x0), dim(x0, r - 1), in(op, 0),
                                 opt_in(op, o.has_residual(), 1), w(op, 0), w(op, 1), o.eps(),
                                 out(op)},
                  stage, -1};
    }
    case fb::OpOptions::GroupNormOptions: {
      const auto& o = *op.options_as_GroupNormOptions();
      const bool tokens = o.layout() == fb::Layout::Tokens;
      const int rows = dim(x0, 0);
      const int cols = tokens ? dim(x0, 1) : dim(x0, 1) * dim(x0, 2);
      float* sc = tokens ? opt_scratch(op, k::groupnorm_tokens_scratch_floats(cols), &extra) : nullptr;
      return Step{PGroupNormStep{tokens, rows, cols, o.groups(), in(op, 0), w(op, 0), w(op, 1),
                                 o.eps(), out(op), sc},
                  stage, extra};
    }
    case fb::OpOptions::MultiHeadAttentionOptions: {
      const auto& o = *op.options_as_MultiHeadAttentionOptions();
      const int kpos = o.has_q_pos() ? 3 : 2;
      const k::MhaShape s{dim(x0, 0), dim(op.inputs()->Get(1), 0), o.embed_dim(), o.num_heads()};
      float* sc = opt_scratch(op, k::mha_packed_scratch_floats(s, threads_), &extra);
      return Step{PMhaStep{s, mha_p(op, 0), in(op, 0), opt_in(op, o.has_q_pos(), 2), in(op, 1),
                           opt_in(op, o.has_k_pos(), kpos), out(op), sc},
                  stage, extra};
    }
    case fb::OpOptions::TransformerEncoderLayerOptions: {
      const auto& o = *op.options_as_TransformerEncoderLayerOptions();
      const int l = dim(x0, 0);
      const k::EncoderLayerPacked wts{mha_p(op, 0), ffn_p(op, 4), ln_w(op, 8), ln_w(op, 10)};
      float* sc = opt_scratch(op, k::encoder_layer_packed_scratch_floats(
                                      l, o.d_model(), o.nhead(), o.dim_ff(), threads_), &extra);
      return Step{PEncoderStep{l, o.d_model(), o.nhead(), o.dim_ff(), o.eps(), wts, in(op, 0),
                               opt_in(op, o.has_pos(), 1), out(op), sc},
                  stage, extra};
    }
    case fb::OpOptions::TransformerDecoderLayerOptions: {
      const auto& o = *op.options_as_TransformerDecoderLayerOptions();
      const int lq = dim(x0, 0), lk = dim(op.inputs()->Get(1), 0);
      const k::DecoderLayerPacked wts{mha_p(op, 0), mha_p(op, 4), ffn_p(op, 8),
                                      ln_w(op, 12), ln_w(op, 14), ln_w(op, 16)};
      const int mpos = o.has_query_pos() ? 3 : 2;
      float* sc = opt_scratch(op, k::decoder_layer_packed_scratch_floats(
                                      lq, lk, o.d_model(), o.nhead(), o.dim_ff(), threads_), &extra);
      return Step{PDecoderStep{lq, lk, o.d_model(), o.nhead(), o.dim_ff(), o.eps(), wts,
                               in(op, 0), in(op, 1), opt_in(op, o.has_query_pos(), 2),
                               opt_in(op, o.has_memory_pos(), mpos), out(op), sc},
                  stage, extra};
    }
    case fb::OpOptions::SinkhornOptions: {
      const auto& o = *op.options_as_SinkhornOptions();
      const int n1 = dim(x0, 0), n2 = dim(op.inputs()->Get(1), 0);
      const size_t doubles = 2 * (static_cast<size_t>(n1) + static_cast<size_t>(n2)) +
                             k::sinkhorn_points_scratch_doubles_simd(n1, n2);
      float* sc = opt_scratch(op, doubles * (sizeof(double) / sizeof(float)), &extra);
      return Step{SinkhornStep{n1, n2, in(op, 0), in(op, 1), o.reg(), o.max_iter(), o.tol(), true, sc, out(op)},
                  stage, extra};
    }
    default: break;
  }
  return bind_reference(op);
}

// (offset, bytes) ranges sorted and merged: a range that starts within `gap` bytes of the end of
// the previous one (the data section's alignment padding) joins it. Empty ranges are dropped.
std::vector<std::pair<size_t, size_t>> merge_ranges(std::vector<std::pair<size_t, size_t>> r, size_t gap) {
  std::sort(r.begin(), r.end());
  std::vector<std::pair<size_t, size_t>> out;
  for (const auto& [off, bytes] : r) {
    if (bytes == 0) continue;
    if (!out.empty() && off <= out.back().first + out.back().second + gap) {
      out.back().second = std::max(out.back().first + out.back().second, off + bytes) - out.back().first;
    } else {
      out.emplace_back(off, bytes);
    }
  }
  return out;
}

std::vector<std::pair<size_t, size_t>> CpuBackend::mapped_weight_ranges(const Model& model) const {
  std::vector<std::pair<size_t, size_t>> r;
  const auto* tensors = model.graph().tensors();
  for (uint32_t i = 0; i < mapped_read_.size(); ++i)
    if (mapped_read_[i]) r.emplace_back(tensors->Get(i)->offset(), tensors->Get(i)->size());
  return merge_ranges(std::move(r), format::kDataAlignment);
}

Status CpuBackend::prepare(const Model& model, unsigned char* arena, const BackendOptions& options) {
  model_ = &model;
  arena_ = arena;
  pool_ = options.reference ? nullptr : options.pool;
  converted_.clear();
  winograd_ = options.winograd_convs;
  const auto* ops = model.graph().ops();
  if (!ops) return Status::Ok();
  for (const fb::Op* op : *ops) OSMI_RETURN_IF_ERROR(convert_weights(*op, options.reference));
  branches_ = BranchRanges{};
  // Exactly two threads: each DarkNet gets one. With more, a branch would still run on one thread
  // and leave the others idle, which is slower than both on all threads (a 3-thread conv scales
  // ~2.6x); splitting the pool between the branches is not done.
  if (pool_ && pool_->threads() == 2 && options.concurrent_branches)
    branches_ = find_concurrent_branches(model);
  mapped_read_.assign(model.graph().tensors()->size(), 0);
  OSMI_RETURN_IF_ERROR(bind_all(options));
  for (int e = 0; e < 3; ++e) {
    if (!extra_need_[e]) continue;
    extra_[e] = Floats(extra_need_[e]);
    std::memset(extra_[e].p, 0, extra_need_[e] * sizeof(float));
  }
  for (Step& s : steps_) {
    if (s.extra_slot < 0) continue;
    float* p = extra_[s.extra_slot].p;
    std::visit([&](auto& a) {
      if constexpr (requires { a.scratch = p; }) a.scratch = p;
    }, s.args);
  }
  return Status::Ok();
}

// Binds every op; the ops of concurrent branches for one thread (their scratch then comes from
// the file's plan, which holds one thread's).
Status CpuBackend::bind_all(const BackendOptions& options) {
  const auto* ops = model_->graph().ops();
  steps_.clear();
  for (size_t& e : extra_need_) e = 0;
  steps_.reserve(ops->size());
  const int pool_threads = pool_ ? pool_->threads() : 1;
  for (int i = 0; i < static_cast<int>(ops->size()); ++i) {
    const bool in_branch = branches_.ok && i >= branches_.region_first() && i <= branches_.region_last();
    threads_ = in_branch ? 1 : pool_threads;
    slot_ = !in_branch ? 0 : i >= branches_.first[0] && i <= branches_.last[0] ? 1 : 2;
    const fb::Op& op = *ops->Get(static_cast<uint32_t>(i));
    steps_.push_back(options.reference ? bind_reference(op) : bind(op));
  }
  threads_ = pool_threads;
  slot_ = 0;
  return Status::Ok();
}

// One branch's ops on the calling thread, kernels single-threaded (no pool).
void CpuBackend::run_branch(int b, RunStats* stats) {
  using Clock = std::chrono::steady_clock;
  const Clock::time_point t0 = Clock::now();
  for (int i = branches_.first[b]; i <= branches_.last[b]; ++i)
    std::visit([](const auto& a) { execute(a, nullptr); }, steps_[static_cast<size_t>(i)].args);
  if (stats) branch_ms_[b] = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

Status CpuBackend::run(RunStats* stats) {
  ThreadPool* pool = pool_;
  using Clock = std::chrono::steady_clock;
  if (stats)
    for (double& t : stats->stage_ms) t = 0;
  const Clock::time_point start = Clock::now();
  Clock::time_point t = start;
  const int n = static_cast<int>(steps_.size());
  const int region_first = branches_.ok ? branches_.region_first() : n;
  const int region_last = branches_.ok ? branches_.region_last() : n;
  for (int i = 0; i < n; ++i) {
    if (i == region_first) {
      // The two DarkNets side by side: pool task b runs branch b on its own thread. Their
      // results are the sequential ones bit for bit (each kernel's result does not depend on
      // its thread count), and the plan was checked to keep their bytes apart.
      struct Ctx { CpuBackend* self; RunStats* stats; } ctx{this, stats};
      pool->run_indexed(2, [](void* c, int b, int) {
        auto* x = static_cast<Ctx*>(c);
        x->self->run_branch(b, x->stats);
      }, &ctx);
      if (stats) {
        // Each DarkNet stage gets its own thread's time; they overlap, so stages sum past total.
        for (int b = 0; b < 2; ++b) stats->stage_ms[steps_[static_cast<size_t>(branches_.first[b])].stage] += branch_ms_[b];
        t = Clock::now();
      }
      i = region_last;
      continue;
    }
    const Step& s = steps_[static_cast<size_t>(i)];
    std::visit([pool](const auto& a) { execute(a, pool); }, s.args);
    if (stats) {
      const Clock::time_point now = Clock::now();
      stats->stage_ms[s.stage] += std::chrono::duration<double, std::milli>(now - t).count();
      t = now;
    }
  }
  // To the end of the last op: without concurrent branches the stages sum to the total exactly.
  if (stats) stats->total_ms = std::chrono::duration<double, std::milli>(t - start).count();
  return Status::Ok();
}

}  // namespace

std::unique_ptr<Backend> make_cpu_backend() { return std::make_unique<CpuBackend>(); }

Status make_backend(Device device, std::unique_ptr<Backend>* out, std::string* note) {
#ifdef OSMI_HAVE_CUDA
  if (device == Device::kCuda || device == Device::kAuto) return make_cuda_backend(device, out, note);
#endif
  switch (device) {
    case Device::kCpu:
    case Device::kAuto:
      *out = make_cpu_backend();
      if (note) *note = device == Device::kAuto ? "auto: CUDA backend not built; running on the CPU" : "CPU";
      return Status::Ok();
    case Device::kCuda:
      return Status(StatusCode::kUnimplemented, "CUDA backend not built");
  }
  return Status(StatusCode::kInvalidArgument,
                "unknown device " + std::to_string(static_cast<int>(device)));
}

}  // namespace osmi::detail
