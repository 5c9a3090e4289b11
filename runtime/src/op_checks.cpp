// Per-op checks against the schema comments in osmi_model.fbs: arity, tensor kinds, shapes that
// follow from the options, and scratch size (from the kernels' own *_scratch_floats functions,
// so the runtime never under-allocates what a kernel writes).
#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <string>
#include <vector>

#include "model_checks.h"
#include "osmi/kernels/conv.h"
#include "osmi/kernels/conv_winograd.h"
#include "osmi/kernels/gemm.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/transformer.h"

namespace osmi::detail {
namespace {

using Dims = std::vector<int64_t>;

class OpChecker {
 public:
  OpChecker(const fb::Model& m, int index)
      : m_(m), op_(*m.ops()->Get(index)), label_(op_label(m, index)) {}

  const fb::Op& op() const { return op_; }
  Status fail(const std::string& what) const {
    return Status(StatusCode::kInvalidModel, label_ + ": " + what);
  }

  size_t n_in() const { return op_.inputs() ? op_.inputs()->size() : 0; }
  size_t n_out() const { return op_.outputs() ? op_.outputs()->size() : 0; }
  size_t n_w() const { return op_.weights() ? op_.weights()->size() : 0; }
  int in(size_t i) const { return op_.inputs()->Get(i); }
  int out(size_t i) const { return op_.outputs()->Get(i); }
  int w(size_t i) const { return op_.weights()->Get(i); }

  // Index ranges and kinds, common to every op type.
  Status check_indices() const {
    const uint32_t n = m_.tensors()->size();
    auto in_range = [&](int idx) { return idx >= 0 && static_cast<uint32_t>(idx) < n; };
    for (size_t i = 0; i < n_in(); ++i) {
      if (!in_range(in(i))) return fail("input " + std::to_string(i) + " index " + std::to_string(in(i)) + " is out of range");
      if (kind(in(i)) == fb::TensorKind::Scratch) return fail("input " + std::to_string(i) + " " + name(in(i)) + " is a Scratch tensor");
    }
    for (size_t i = 0; i < n_out(); ++i) {
      if (!in_range(out(i))) return fail("output " + std::to_string(i) + " index " + std::to_string(out(i)) + " is out of range");
      const fb::TensorKind k = kind(out(i));
      if (k != fb::TensorKind::Activation && k != fb::TensorKind::Output) {
        return fail("output " + std::to_string(i) + " " + name(out(i)) + " has kind " +
                    fb::EnumNameTensorKind(k) + ", expected Activation or Output");
      }
    }
    for (size_t i = 0; i < n_w(); ++i) {
      if (!in_range(w(i))) return fail("weight " + std::to_string(i) + " index " + std::to_string(w(i)) + " is out of range");
      if (kind(w(i)) != fb::TensorKind::Weight) {
        return fail("weight " + std::to_string(i) + " " + name(w(i)) + " has kind " +
                    fb::EnumNameTensorKind(kind(w(i))) + ", expected Weight");
      }
    }
    const int s = op_.scratch();
    if (s != -1) {
      if (!in_range(s)) return fail("scratch index " + std::to_string(s) + " is out of range");
      if (kind(s) != fb::TensorKind::Scratch) {
        return fail("scratch " + name(s) + " has kind " + fb::EnumNameTensorKind(kind(s)) +
                    ", expected Scratch");
      }
    }
    if (op_.stage() < fb::Stage::MIN || op_.stage() > fb::Stage::MAX) {
      return fail("unknown stage " + std::to_string(int(op_.stage())));
    }
    return Status::Ok();
  }

  Status arity(size_t ins, size_t outs, size_t ws) const {
    if (n_in() != ins || n_out() != outs || n_w() != ws) {
      return fail("expects " + std::to_string(ins) + " inputs, " + std::to_string(outs) +
                  " outputs and " + std::to_string(ws) + " weights, has " +
                  std::to_string(n_in()) + ", " + std::to_string(n_out()) + " and " +
                  std::to_string(n_w()));
    }
    return Status::Ok();
  }

  Dims shape(int idx) const {
    const auto* s = m_.tensors()->Get(idx)->shape();
    return Dims(s->begin(), s->end());
  }
  std::string name(int idx) const { return "'" + m_.tensors()->Get(idx)->name()->str() + "'"; }
  fb::TensorKind kind(int idx) const { return m_.tensors()->Get(idx)->kind(); }
  uint32_t packing(int idx) const { return m_.tensors()->Get(idx)->packing(); }
  bool has_scratch() const { return op_.scratch() != -1; }

  // role: "input 0", "weight 3", "output 0"
  Status expect(const std::string& role, int idx, const Dims& want) const {
    const Dims got = shape(idx);
    if (got != want) {
      return fail(role + " " + name(idx) + " has shape " + shape_text(got) + ", expected " +
                  shape_text(want));
    }
    return Status::Ok();
  }
  Status expect_rank(const std::string& role, int idx, size_t rank) const {
    if (shape(idx).size() != rank) {
      return fail(role + " " + name(idx) + " has shape " + shape_text(shape(idx)) +
                  ", expected rank " + std::to_string(rank));
    }
    return Status::Ok();
  }
  // A row-major [rows, cols] matrix under any shape whose last dim is cols: [64] and [1,64]
  // hold the same bytes, so a rank-1 vector and a one-row matrix are interchangeable.
  Status expect_matrix(const std::string& role, int idx, int64_t rows, int64_t cols) const {
    const Dims got = shape(idx);
    int64_t elements = 1;
    for (int64_t d : got) elements *= d;  // < 2^31, checked with the tensor table
    if (got.back() != cols || elements != rows * cols) {
      return fail(role + " " + name(idx) + " has shape " + shape_text(got) + ", expected " +
                  std::to_string(rows) + " rows of " + std::to_string(cols));
    }
    return Status::Ok();
  }
  Status expect_in(size_t i, const Dims& want) const { return expect("input " + std::to_string(i), in(i), want); }
  Status expect_w(size_t i, const Dims& want) const { return expect("weight " + std::to_string(i), w(i), want); }
  Status expect_out(size_t i, const Dims& want) const { return expect("output " + std::to_string(i), out(i), want); }

  Status no_scratch() const {
    if (op_.scratch() != -1) return fail("takes no scratch tensor, has " + name(op_.scratch()));
    return Status::Ok();
  }
  Status scratch_floats(size_t floats) const { return scratch_bytes(floats * sizeof(float)); }
  Status scratch_bytes(size_t bytes) const {
    if (op_.scratch() == -1) return fail("needs a scratch tensor of " + std::to_string(bytes) + " bytes, has none");
    const uint64_t have = m_.tensors()->Get(op_.scratch())->size();
    if (have < bytes) {
      return fail("scratch " + name(op_.scratch()) + " has " + std::to_string(have) +
                  " bytes, the kernel needs " + std::to_string(bytes) +
                  " (a file from another osmi version: convert it again)");
    }
    return Status::Ok();
  }

 private:
  const fb::Model& m_;
  const fb::Op& op_;
  std::string label_;
};

bool positive_finite(double v) { return std::isfinite(v) && v > 0; }
bool known_activation(fb::Activation a) { return a >= fb::Activation::MIN && a <= fb::Activation::MAX; }

// Weight shapes of one nn.MultiheadAttention starting at weight `first`.
Status check_mha_weights(const OpChecker& c, size_t first, int64_t e) {
  OSMI_RETURN_IF_ERROR(c.expect_w(first + 0, {3 * e, e}));
  OSMI_RETURN_IF_ERROR(c.expect_w(first + 1, {3 * e}));
  OSMI_RETURN_IF_ERROR(c.expect_w(first + 2, {e, e}));
  return c.expect_w(first + 3, {e});
}
// linear1.w, linear1.b, linear2.w, linear2.b starting at `first`.
Status check_ffn_weights(const OpChecker& c, size_t first, int64_t e, int64_t ff) {
  OSMI_RETURN_IF_ERROR(c.expect_w(first + 0, {ff, e}));
  OSMI_RETURN_IF_ERROR(c.expect_w(first + 1, {ff}));
  OSMI_RETURN_IF_ERROR(c.expect_w(first + 2, {e, ff}));
  return c.expect_w(first + 3, {e});
}
Status check_norm_weights(const OpChecker& c, size_t first, size_t count, int64_t e) {
  for (size_t i = 0; i < count; ++i) OSMI_RETURN_IF_ERROR(c.expect_w(first + i, {e}));
  return Status::Ok();
}

bool any_packed(const OpChecker& c, std::initializer_list<size_t> slots) {
  for (size_t slot : slots)
    if (c.packing(c.w(slot)) != format::kPackingRowMajor) return true;
  return false;
}
// mha_packed slices q|k|v out of the packed in_proj at 16-row panel boundaries.
Status packed_layer_width(const OpChecker& c, int64_t e) {
  if (e % kernels::kGemmNr != 0) {
    return c.fail("has packed weights but d_model " + std::to_string(e) +
                  " is not a multiple of " + std::to_string(kernels::kGemmNr) +
                  " (the packed attention kernel needs that)");
  }
  return Status::Ok();
}

// Which weight layouts each op reads: the GEMM operand of Conv2d (ConvRowTile12), of Linear and
// of the transformer layers' projections and FFN (GemmPanel16); everything else row-major, and
// a Weight read as an op input (e.g. a query embedding) is always row-major.
Status check_packings(const OpChecker& c) {
  uint32_t packed_id = format::kPackingRowMajor;
  std::vector<size_t> slots;
  switch (c.op().options_type()) {
    case fb::OpOptions::Conv2dOptions: packed_id = format::kPackingConvRowTile12; slots = {0}; break;
    case fb::OpOptions::LinearOptions: packed_id = format::kPackingGemmPanel16; slots = {0}; break;
    case fb::OpOptions::MultiHeadAttentionOptions:
      packed_id = format::kPackingGemmPanel16; slots = {0, 2}; break;
    case fb::OpOptions::TransformerEncoderLayerOptions:
      packed_id = format::kPackingGemmPanel16; slots = {0, 2, 4, 6}; break;
    case fb::OpOptions::TransformerDecoderLayerOptions:
      packed_id = format::kPackingGemmPanel16; slots = {0, 2, 4, 6, 8, 10}; break;
    default: break;
  }
  const bool conv = c.op().options_type() == fb::OpOptions::Conv2dOptions;
  for (size_t i = 0; i < c.n_w(); ++i) {
    const uint32_t p = c.packing(c.w(i));
    if (p == format::kPackingRowMajor) continue;
    // A Conv2d's optional third weight is its Winograd U (check_conv checks its packing and
    // shape against the stride).
    if (conv && i == 2 && format::is_winograd_packing(p)) continue;
    bool ok = false;
    for (size_t s : slots) ok = ok || (s == i && p == packed_id);
    if (!ok) {
      return c.fail("weight " + std::to_string(i) + " " + c.name(c.w(i)) + " has packing " +
                    std::to_string(p) + " (" + packing_name(p) + "), but this op reads it as " +
                    (std::find(slots.begin(), slots.end(), i) != slots.end()
                         ? std::string(packing_name(packed_id)) + " or RowMajor"
                     : conv && i == 2 ? std::string("WinogradF2x3, WinogradF2x3S2 or WinogradF4x3")
                                      : std::string("RowMajor")));
    }
  }
  for (size_t i = 0; i < c.n_in(); ++i) {
    if (c.kind(c.in(i)) == fb::TensorKind::Weight && c.packing(c.in(i)) != format::kPackingRowMajor) {
      return c.fail("input " + std::to_string(i) + " " + c.name(c.in(i)) + " is a Weight with packing " +
                    std::to_string(c.packing(c.in(i))) + "; op inputs must be RowMajor");
    }
  }
  return Status::Ok();
}

Status check_conv(const OpChecker& c, const fb::Conv2dOptions& o) {
  if (o.kernel() < 1 || o.stride() < 1) return c.fail("kernel and stride must be >= 1");
  if (!known_activation(o.activation())) return c.fail("unknown activation");
  if (!std::isfinite(o.negative_slope())) return c.fail("negative_slope is not finite");
  // weights: [weight, bias] or [weight, bias, winograd_u]
  OSMI_RETURN_IF_ERROR(c.arity(o.has_residual() ? 2 : 1, 1, c.n_w() == 3 ? 3 : 2));
  OSMI_RETURN_IF_ERROR(c.expect_rank("input 0", c.in(0), 3));
  OSMI_RETURN_IF_ERROR(c.expect_rank("weight 0", c.w(0), 4));
  const Dims x = c.shape(c.in(0));
  const int64_t cout = c.shape(c.w(0))[0], k = o.kernel(), s = o.stride();
  OSMI_RETURN_IF_ERROR(c.expect_w(0, {cout, x[0], k, k}));
  OSMI_RETURN_IF_ERROR(c.expect_w(1, {cout}));
  if (c.n_w() == 3) {
    const uint32_t want = k == 3 ? format::winograd_packing_for_stride(static_cast<int>(s)) : 0;
    if (want == 0) {
      return c.fail("has a Winograd weight (weight 2 " + c.name(c.w(2)) + ") but is a " +
                    std::to_string(k) + "x" + std::to_string(k) + " stride-" + std::to_string(s) +
                    " conv; Winograd F(2x2, 3x3) needs 3x3 stride 1 or 2");
    }
    const uint32_t p = c.packing(c.w(2));
    if (!format::winograd_packing_fits_stride(p, static_cast<int>(s))) {
      return c.fail("weight 2 " + c.name(c.w(2)) + " has packing " + std::to_string(p) + " (" +
                    packing_name(p) + "); the third weight of a stride-" + std::to_string(s) +
                    " Conv2d must be " + packing_name(want) +
                    (s == 1 ? std::string(" or ") + packing_name(format::kPackingWinogradF4x3) : std::string()));
    }
    const int64_t a = format::winograd_packing_patch(p);
    OSMI_RETURN_IF_ERROR(c.expect_w(2, {cout, x[0], a, a}));
  }
  const int64_t ho = (x[1] + 2 * (k / 2) - k) / s + 1, wo = (x[2] + 2 * (k / 2) - k) / s + 1;
  if (x[1] + 2 * (k / 2) < k || x[2] + 2 * (k / 2) < k) return c.fail("input is smaller than the kernel");
  OSMI_RETURN_IF_ERROR(c.expect_out(0, {cout, ho, wo}));
  if (o.has_residual()) OSMI_RETURN_IF_ERROR(c.expect_in(1, {cout, ho, wo}));
  // The reference kernel needs no scratch; a packed weight promises the packed kernel's
  // one-thread im2col scratch in the arena (more threads: the Session adds the rest).
  if (c.packing(c.w(0)) == format::kPackingConvRowTile12) {
    const kernels::Conv2dShape cs{static_cast<int>(x[0]), static_cast<int>(x[1]),
                                  static_cast<int>(x[2]), static_cast<int>(cout),
                                  static_cast<int>(k), static_cast<int>(s)};
    return c.scratch_floats(kernels::conv2d_scratch_floats(cs, 1));
  }
  return Status::Ok();
}

Status check_avgpool(const OpChecker& c, const fb::AvgPool2dOptions& o) {
  if (o.kernel() != 2 || o.stride() != 2) {
    return c.fail("only kernel 2 stride 2 pooling is supported, got kernel " +
                  std::to_string(o.kernel()) + " stride " + std::to_string(o.stride()));
  }
  OSMI_RETURN_IF_ERROR(c.arity(1, 1, 0));
  OSMI_RETURN_IF_ERROR(c.no_scratch());
  OSMI_RETURN_IF_ERROR(c.expect_rank("input 0", c.in(0), 3));
  const Dims x = c.shape(c.in(0));
  if (x[1] < 2 || x[2] < 2) return c.fail("input is smaller than the 2x2 window");
  return c.expect_out(0, {x[0], x[1] / 2, x[2] / 2});
}

Status check_concat(const OpChecker& c, const fb::ConcatOptions& o) {
  if (c.n_in() < 1 || c.n_out() != 1 || c.n_w() != 0) {
    return c.fail("expects >= 1 inputs, 1 output and 0 weights");
  }
  OSMI_RETURN_IF_ERROR(c.no_scratch());
  Dims y = c.shape(c.in(0));
  if (o.axis() < 0 || static_cast<size_t>(o.axis()) >= y.size()) {
    return c.fail("axis " + std::to_string(o.axis()) + " is out of range for rank " + std::to_string(y.size()));
  }
  const size_t axis = static_cast<size_t>(o.axis());
  for (size_t i = 1; i < c.n_in(); ++i) {
    Dims xi = c.shape(c.in(i));
    if (xi.size() != y.size()) return c.fail("input " + std::to_string(i) + " " + c.name(c.in(i)) + " has a different rank");
    for (size_t d = 0; d < y.size(); ++d) {
      if (d != axis && xi[d] != y[d]) {
        return c.fail("input " + std::to_string(i) + " " + c.name(c.in(i)) + " has shape " +
                      shape_text(xi) + ", which differs from input 0 off the concat axis");
      }
    }
    y[axis] += xi[axis];
  }
  return c.expect_out(0, y);
}

Status check_to_tokens(const OpChecker& c) {
  OSMI_RETURN_IF_ERROR(c.arity(1, 1, 0));
  OSMI_RETURN_IF_ERROR(c.no_scratch());
  OSMI_RETURN_IF_ERROR(c.expect_rank("input 0", c.in(0), 3));
  const Dims x = c.shape(c.in(0));
  return c.expect_out(0, {x[1] * x[2], x[0]});
}

Status check_linear(const OpChecker& c, const fb::LinearOptions& o) {
  if (!known_activation(o.activation())) return c.fail("unknown activation");
  if (!std::isfinite(o.negative_slope())) return c.fail("negative_slope is not finite");
  OSMI_RETURN_IF_ERROR(c.arity(o.has_residual() ? 2 : 1, 1, o.has_bias() ? 2 : 1));
  OSMI_RETURN_IF_ERROR(c.no_scratch());
  OSMI_RETURN_IF_ERROR(c.expect_rank("weight 0", c.w(0), 2));
  const Dims x = c.shape(c.in(0));  // [..., K]: all leading dims are rows
  int64_t rows = 1;
  for (size_t d = 0; d + 1 < x.size(); ++d) rows *= x[d];
  const int64_t n = c.shape(c.w(0))[0];
  OSMI_RETURN_IF_ERROR(c.expect_w(0, {n, x.back()}));
  if (o.has_bias()) OSMI_RETURN_IF_ERROR(c.expect_w(1, {n}));
  OSMI_RETURN_IF_ERROR(c.expect_matrix("output 0", c.out(0), rows, n));
  if (o.has_residual()) OSMI_RETURN_IF_ERROR(c.expect_matrix("input 1", c.in(1), rows, n));
  return Status::Ok();
}

Status check_layernorm(const OpChecker& c, const fb::LayerNormOptions& o) {
  if (!positive_finite(o.eps())) return c.fail("eps must be positive and finite");
  OSMI_RETURN_IF_ERROR(c.arity(o.has_residual() ? 2 : 1, 1, 2));
  OSMI_RETURN_IF_ERROR(c.no_scratch());
  const Dims x = c.shape(c.in(0));
  OSMI_RETURN_IF_ERROR(c.expect_w(0, {x.back()}));
  OSMI_RETURN_IF_ERROR(c.expect_w(1, {x.back()}));
  OSMI_RETURN_IF_ERROR(c.expect_out(0, x));
  if (o.has_residual()) OSMI_RETURN_IF_ERROR(c.expect_in(1, x));
  return Status::Ok();
}

Status check_groupnorm(const OpChecker& c, const fb::GroupNormOptions& o) {
  if (!positive_finite(o.eps())) return c.fail("eps must be positive and finite");
  if (o.layout() != fb::Layout::NCHW && o.layout() != fb::Layout::Tokens) return c.fail("unknown layout");
  OSMI_RETURN_IF_ERROR(c.arity(1, 1, 2));
  OSMI_RETURN_IF_ERROR(c.no_scratch());
  const bool tokens = o.layout() == fb::Layout::Tokens;
  OSMI_RETURN_IF_ERROR(c.expect_rank("input 0", c.in(0), tokens ? 2 : 3));
  const Dims x = c.shape(c.in(0));
  const int64_t ch = tokens ? x[1] : x[0];
  if (o.groups() < 1 || ch % o.groups() != 0) {
    return c.fail("channels " + std::to_string(ch) + " are not divisible into " + std::to_string(o.groups()) + " groups");
  }
  OSMI_RETURN_IF_ERROR(c.expect_w(0, {ch}));
  OSMI_RETURN_IF_ERROR(c.expect_w(1, {ch}));
  return c.expect_out(0, x);
}

Status check_heads(const OpChecker& c, int e, int heads) {
  if (e < 1 || heads < 1 || e % heads != 0) {
    return c.fail("embed dim " + std::to_string(e) + " is not divisible by " + std::to_string(heads) + " heads");
  }
  return Status::Ok();
}

// Rows of a rank-2 [L, e] input; fails unless the shape is [?, e].
Status token_rows(const OpChecker& c, size_t input, int64_t e, int64_t* rows) {
  OSMI_RETURN_IF_ERROR(c.expect_rank("input " + std::to_string(input), c.in(input), 2));
  *rows = c.shape(c.in(input))[0];
  return c.expect_in(input, {*rows, e});
}

Status check_mha(const OpChecker& c, const fb::MultiHeadAttentionOptions& o) {
  OSMI_RETURN_IF_ERROR(check_heads(c, o.embed_dim(), o.num_heads()));
  const size_t ins = 2 + (o.has_q_pos() ? 1 : 0) + (o.has_k_pos() ? 1 : 0);
  OSMI_RETURN_IF_ERROR(c.arity(ins, 1, 4));
  const int64_t e = o.embed_dim();
  int64_t lq = 0, lk = 0;
  OSMI_RETURN_IF_ERROR(token_rows(c, 0, e, &lq));
  OSMI_RETURN_IF_ERROR(token_rows(c, 1, e, &lk));
  size_t next = 2;
  if (o.has_q_pos()) OSMI_RETURN_IF_ERROR(c.expect_in(next++, {lq, e}));
  if (o.has_k_pos()) OSMI_RETURN_IF_ERROR(c.expect_in(next++, {lk, e}));
  OSMI_RETURN_IF_ERROR(check_mha_weights(c, 0, e));
  OSMI_RETURN_IF_ERROR(c.expect_out(0, {lq, e}));
  if (any_packed(c, {0, 2})) OSMI_RETURN_IF_ERROR(packed_layer_width(c, e));
  return c.scratch_floats(kernels::mha_scratch_floats(
      {static_cast<int>(lq), static_cast<int>(lk), o.embed_dim(), o.num_heads()}));
}

Status check_encoder(const OpChecker& c, const fb::TransformerEncoderLayerOptions& o) {
  OSMI_RETURN_IF_ERROR(check_heads(c, o.d_model(), o.nhead()));
  if (o.dim_ff() < 1) return c.fail("dim_ff must be >= 1");
  if (!positive_finite(o.eps())) return c.fail("eps must be positive and finite");
  OSMI_RETURN_IF_ERROR(c.arity(o.has_pos() ? 2 : 1, 1, 12));
  const int64_t e = o.d_model();
  int64_t l = 0;
  OSMI_RETURN_IF_ERROR(token_rows(c, 0, e, &l));
  if (o.has_pos()) OSMI_RETURN_IF_ERROR(c.expect_in(1, {l, e}));
  OSMI_RETURN_IF_ERROR(check_mha_weights(c, 0, e));
  OSMI_RETURN_IF_ERROR(check_ffn_weights(c, 4, e, o.dim_ff()));
  OSMI_RETURN_IF_ERROR(check_norm_weights(c, 8, 4, e));
  OSMI_RETURN_IF_ERROR(c.expect_out(0, {l, e}));
  OSMI_RETURN_IF_ERROR(c.scratch_floats(kernels::encoder_layer_scratch_floats(
      static_cast<int>(l), o.d_model(), o.nhead(), o.dim_ff())));
  if (!any_packed(c, {0, 2, 4, 6})) return Status::Ok();
  OSMI_RETURN_IF_ERROR(packed_layer_width(c, e));
  return c.scratch_floats(kernels::encoder_layer_packed_scratch_floats(
      static_cast<int>(l), o.d_model(), o.nhead(), o.dim_ff(), 1));
}

Status check_decoder(const OpChecker& c, const fb::TransformerDecoderLayerOptions& o) {
  OSMI_RETURN_IF_ERROR(check_heads(c, o.d_model(), o.nhead()));
  if (o.dim_ff() < 1) return c.fail("dim_ff must be >= 1");
  if (!positive_finite(o.eps())) return c.fail("eps must be positive and finite");
  const size_t ins = 2 + (o.has_query_pos() ? 1 : 0) + (o.has_memory_pos() ? 1 : 0);
  OSMI_RETURN_IF_ERROR(c.arity(ins, 1, 18));
  const int64_t e = o.d_model();
  int64_t lq = 0, lk = 0;
  OSMI_RETURN_IF_ERROR(token_rows(c, 0, e, &lq));
  OSMI_RETURN_IF_ERROR(token_rows(c, 1, e, &lk));
  size_t next = 2;
  if (o.has_query_pos()) OSMI_RETURN_IF_ERROR(c.expect_in(next++, {lq, e}));
  if (o.has_memory_pos()) OSMI_RETURN_IF_ERROR(c.expect_in(next++, {lk, e}));
  OSMI_RETURN_IF_ERROR(check_mha_weights(c, 0, e));
  OSMI_RETURN_IF_ERROR(check_mha_weights(c, 4, e));
  OSMI_RETURN_IF_ERROR(check_ffn_weights(c, 8, e, o.dim_ff()));
  OSMI_RETURN_IF_ERROR(check_norm_weights(c, 12, 6, e));
  OSMI_RETURN_IF_ERROR(c.expect_out(0, {lq, e}));
  OSMI_RETURN_IF_ERROR(c.scratch_floats(kernels::decoder_layer_scratch_floats(
      static_cast<int>(lq), static_cast<int>(lk), o.d_model(), o.nhead(), o.dim_ff())));
  if (!any_packed(c, {0, 2, 4, 6, 8, 10})) return Status::Ok();
  OSMI_RETURN_IF_ERROR(packed_layer_width(c, e));
  return c.scratch_floats(kernels::decoder_layer_packed_scratch_floats(
      static_cast<int>(lq), static_cast<int>(lk), o.d_model(), o.nhead(), o.dim_ff(), 1));
}

Status check_posenc(const OpChecker& c, const fb::SinePosEnc2DOptions& o) {
  if (o.h() < 1 || o.w() < 1 || o.num_feats() < 1) return c.fail("h, w and num_feats must be >= 1");
  if (!positive_finite(o.temperature()) || !std::isfinite(o.scale()) || !std::isfinite(o.eps())) {
    return c.fail("temperature must be positive; scale and eps finite");
  }
  OSMI_RETURN_IF_ERROR(c.arity(0, 1, 0));
  OSMI_RETURN_IF_ERROR(c.no_scratch());
  return c.expect_out(0, {int64_t{o.h()} * o.w(), 2 * int64_t{o.num_feats()}});
}

Status check_sigmoid(const OpChecker& c) {
  OSMI_RETURN_IF_ERROR(c.arity(1, 1, 0));
  OSMI_RETURN_IF_ERROR(c.no_scratch());
  return c.expect_out(0, c.shape(c.in(0)));
}

Status check_max_over_axis(const OpChecker& c, const fb::MaxOverAxisOptions& o) {
  if (o.axis() != 0 && o.axis() != 1) return c.fail("axis must be 0 or 1, got " + std::to_string(o.axis()));
  OSMI_RETURN_IF_ERROR(c.arity(1, 1, 0));
  OSMI_RETURN_IF_ERROR(c.no_scratch());
  OSMI_RETURN_IF_ERROR(c.expect_rank("input 0", c.in(0), 2));
  const Dims x = c.shape(c.in(0));
  return c.expect_out(0, {o.axis() == 0 ? x[1] : x[0]});
}

Status check_fill(const OpChecker& c, const fb::FillOptions& o) {
  if (!std::isfinite(o.value())) return c.fail("fill value is not finite");
  OSMI_RETURN_IF_ERROR(c.arity(0, 1, 0));
  return c.no_scratch();
}

Status check_sinkhorn(const OpChecker& c, const fb::SinkhornOptions& o) {
  if (!positive_finite(o.reg()) || o.max_iter() < 1 || !std::isfinite(o.tol()) || o.tol() < 0) {
    return c.fail("needs reg > 0, max_iter >= 1 and a finite tol >= 0");
  }
  OSMI_RETURN_IF_ERROR(c.arity(2, 1, 0));
  OSMI_RETURN_IF_ERROR(c.expect_rank("input 0", c.in(0), 2));
  OSMI_RETURN_IF_ERROR(c.expect_rank("input 1", c.in(1), 2));
  const int64_t n1 = c.shape(c.in(0))[0], n2 = c.shape(c.in(1))[0];
  OSMI_RETURN_IF_ERROR(c.expect_in(0, {n1, 2}));
  OSMI_RETURN_IF_ERROR(c.expect_in(1, {n2, 2}));
  OSMI_RETURN_IF_ERROR(c.expect_out(0, {1}));
  return c.scratch_bytes(sinkhorn_op_scratch_bytes(static_cast<int>(n1), static_cast<int>(n2)));
}

}  // namespace

std::string op_type_name(fb::OpOptions type) {
  if (type <= fb::OpOptions::NONE || type > fb::OpOptions::MAX) return "unknown";
  std::string n = fb::EnumNameOpOptions(type);
  const std::string suffix = "Options";
  if (n.size() > suffix.size() && n.ends_with(suffix)) n.resize(n.size() - suffix.size());
  return n;
}

std::string op_label(const fb::Model& m, int index) {
  const fb::Op& op = *m.ops()->Get(index);
  const std::string name = op.name() ? op.name()->str() : "";
  return "op " + std::to_string(index) + " '" + name + "' (" + op_type_name(op.options_type()) + ")";
}

size_t dtype_size(fb::DType dtype) {
  switch (dtype) {
    case fb::DType::F32: return 4;
    case fb::DType::F16: return 2;
    case fb::DType::BF16: return 2;
    case fb::DType::I8: return 1;
    case fb::DType::I32: return 4;
  }
  return 0;
}

std::string shape_text(const std::vector<int64_t>& dims) {
  std::string s = "[";
  for (size_t i = 0; i < dims.size(); ++i) s += (i ? "," : "") + std::to_string(dims[i]);
  return s + "]";
}

size_t sinkhorn_op_scratch_bytes(int n1, int n2) {
  return (2 * static_cast<size_t>(n1) + 2 * static_cast<size_t>(n2) +
          kernels::sinkhorn_points_scratch_doubles(n1, n2)) * sizeof(double);
}

Status check_op(const fb::Model& m, int index) {
  const OpChecker c(m, index);
  const fb::Op& op = c.op();
  if (op.options_type() <= fb::OpOptions::NONE || op.options_type() > fb::OpOptions::MAX) {
    return c.fail("unknown op type " + std::to_string(int(op.options_type())));
  }
  // The FlatBuffers verifier skips unknown union members, but for known ones it has verified
  // the table; a known type with absent options is still possible.
  if (!op.options()) return c.fail("has no options table");
  OSMI_RETURN_IF_ERROR(c.check_indices());
  OSMI_RETURN_IF_ERROR(check_packings(c));
  switch (op.options_type()) {
    case fb::OpOptions::Conv2dOptions: return check_conv(c, *op.options_as_Conv2dOptions());
    case fb::OpOptions::AvgPool2dOptions: return check_avgpool(c, *op.options_as_AvgPool2dOptions());
    case fb::OpOptions::ConcatOptions: return check_concat(c, *op.options_as_ConcatOptions());
    case fb::OpOptions::ToTokensOptions: return check_to_tokens(c);
    case fb::OpOptions::LinearOptions: return check_linear(c, *op.options_as_LinearOptions());
    case fb::OpOptions::LayerNormOptions: return check_layernorm(c, *op.options_as_LayerNormOptions());
    case fb::OpOptions::GroupNormOptions: return check_groupnorm(c, *op.options_as_GroupNormOptions());
    case fb::OpOptions::MultiHeadAttentionOptions: return check_mha(c, *op.options_as_MultiHeadAttentionOptions());
    case fb::OpOptions::TransformerEncoderLayerOptions: return check_encoder(c, *op.options_as_TransformerEncoderLayerOptions());
    case fb::OpOptions::TransformerDecoderLayerOptions: return check_decoder(c, *op.options_as_TransformerDecoderLayerOptions());
    case fb::OpOptions::SinePosEnc2DOptions: return check_posenc(c, *op.options_as_SinePosEnc2DOptions());
    case fb::OpOptions::SigmoidOptions: return check_sigmoid(c);
    case fb::OpOptions::MaxOverAxisOptions: return check_max_over_axis(c, *op.options_as_MaxOverAxisOptions());
    case fb::OpOptions::FillOptions: return check_fill(c, *op.options_as_FillOptions());
    case fb::OpOptions::SinkhornOptions: return check_sinkhorn(c, *op.options_as_SinkhornOptions());
    case fb::OpOptions::NONE: break;
  }
  return c.fail("unknown op type");
}

}  // namespace osmi::detail
