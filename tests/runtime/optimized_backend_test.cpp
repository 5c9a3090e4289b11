// The optimized CPU backend (default: packed SIMD kernels over the Session's ThreadPool) against
// reference mode (SessionOptions::reference_kernels, the scalar reference kernels) on the same
// file, for every ISA this CPU runs (kernels::set_isa) and 1, 2 and 3 threads, on row-major
// files (weights packed once at create) and pre-packed files (as osmi-convert writes them).
//
// Tolerance: spec §13 per module, |opt - ref| <= 1e-4 * (1 + max|ref|) over each output. The
// packed kernels reassociate the float32 sums (SIMD lanes, K blocking, online softmax, float
// LayerNorm statistics); the kernels' own tests bound each op by O(K * FLT_EPSILON), and these
// models have K <= 216, so 1e-4 leaves a wide margin yet catches any wrong pointer, layout or
// epilogue (those give O(1) errors). Across thread counts the kernels guarantee bit-identical
// results (every output element is computed by one thread in a fixed order: gemm.h, conv.h,
// attention.h, norm.h), so 2 and 3 threads must equal 1 thread bit for bit.
#include <gtest/gtest.h>

#include <sys/resource.h>
#include <unistd.h>

#include <cmath>
#include <fstream>
#include <map>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "../common/isa_param.h"
#include "graph_builder.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/session.h"

namespace osmi::test {
namespace {

namespace k = osmi::kernels;

// Every op type, widths a multiple of 16 (packed attention path).
GraphBuilder all_ops(uint32_t seed) {
  GraphBuilder g(seed);
  const int img = g.input("img", {3, 12, 10});
  const int c1 = g.conv2d("conv1", img, 20, 3, 1, fb::Activation::LeakyReLU);  // cout % 12 != 0
  // 3x3 stride 1 with >= 16 input channels: Winograd by default (conv_winograd_pays).
  const int c1w = g.conv2d("conv1w", c1, 20, 3, 1, fb::Activation::LeakyReLU);
  const int c1b = g.conv2d("conv1b", c1w, 8, 1, 1, fb::Activation::LeakyReLU);  // 1x1
  const int res = g.input("res", {8, 6, 5});
  const int c2 = g.conv2d("conv2", c1b, 8, 3, 2, fb::Activation::ReLU, res);   // s2 + residual
  const int pool = g.avgpool("pool", c2);                                       // [8,3,2]
  const int tok = g.to_tokens("tokens", pool);                                  // [6,8]
  const int lang = g.input("lang", {1, 8});
  const int lin = g.linear("proj", tok, 16, fb::Activation::LeakyReLU);         // [6,16]
  const int pe = g.posenc("pe", 3, 2, 8);                                       // [6,16]
  const int gn = g.groupnorm_tokens("gn", lin, 4);
  const int enc = g.encoder("enc", gn, 4, 32, pe);
  const int mem = g.linear("lang_proj", lang, 16);                              // [1,16]
  const int attn = g.mha("attn", enc, mem, 4);                                  // lk = 1
  const int self = g.mha("self", attn, attn, 2, pe, pe);                        // positions
  const int query = g.weight("query_embed", {3, 16});
  OpSpec fill("zeros", fb::OpOptions::FillOptions, [](flatbuffers::FlatBufferBuilder& f) {
    return fb::CreateFillOptions(f, 0.0f).Union();
  });
  const int tgt = g.activation("tgt", {3, 16});
  fill.outputs = {tgt};
  g.add_op(std::move(fill));
  const int dec = g.decoder("dec", tgt, self, 4, 32, query, pe);
  const int lnr = g.layernorm("ln", dec, tgt);
  const int head = g.linear("head", lnr, 2, fb::Activation::None, true, -1);
  const int sig = g.sigmoid("sig", head);                                       // [3,2]
  const int cat = g.concat("cat", {sig, sig}, 0);
  const int mx = g.max_over_axis("mx", cat, 0);
  const int gt = g.input("gt", {4, 2});
  const int ot = g.sinkhorn("ot", sig, gt, 0.05);
  g.mark_output(c2);
  g.mark_output(enc);
  g.mark_output(mx);
  g.mark_output(ot);
  g.mark_output(lnr);
  return g;
}

// Width 24 (not a multiple of 16): MHA / layers fall back to the reference kernels in
// optimized mode, the rest is packed.
GraphBuilder narrow(uint32_t seed) {
  GraphBuilder g(seed);
  const int x = g.input("x", {5, 12});
  const int lin = g.linear("proj", x, 24, fb::Activation::ReLU);
  const int enc = g.encoder("enc", lin, 3, 40);
  const int attn = g.mha("attn", enc, enc, 4);
  const int dec = g.decoder("dec", attn, enc, 2, 16);
  const int ln = g.layernorm("ln", dec, attn);
  g.mark_output(ln);
  return g;
}

using Outputs = std::map<std::string, std::vector<float>>;

Outputs outputs_of(const Session& s, const GraphBuilder& g) {
  Outputs out;
  for (int t : g.model_outputs) {
    size_t n = 0;
    const float* p = s.output_data(g.tensors[t].name, &n);
    out[g.tensors[t].name] = std::vector<float>(p, p + n);
  }
  return out;
}

Outputs run_once(const Model& m, const GraphBuilder& g, const SessionOptions& o,
                 std::unique_ptr<Session>* keep = nullptr) {
  std::unique_ptr<Session> s;
  const Status st = Session::create(m, o, &s);
  EXPECT_TRUE(st.ok()) << st.message();
  if (!s) return {};
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-1, 1);
  for (int t : g.model_inputs) {
    std::vector<float> v(g.tensors[t].elements());
    for (float& x : v) x = u(rng);
    EXPECT_TRUE(s->set_input(g.tensors[t].name, v.data(), v.size()).ok());
  }
  EXPECT_TRUE(s->run().ok());
  Outputs out = outputs_of(*s, g);
  if (keep) *keep = std::move(s);
  return out;
}

void expect_close(const Outputs& got, const Outputs& want, const std::string& what) {
  for (const auto& [name, ref] : want) {
    const std::vector<float>& v = got.at(name);
    ASSERT_EQ(v.size(), ref.size());
    double max_ref = 0, max_d = 0;
    for (size_t i = 0; i < ref.size(); ++i) {
      max_ref = std::max(max_ref, std::abs(double(ref[i])));
      ASSERT_TRUE(std::isfinite(v[i])) << what << " " << name << "[" << i << "]";
      max_d = std::max(max_d, std::abs(double(v[i]) - ref[i]));
    }
    EXPECT_LE(max_d, 1e-4 * (1 + max_ref)) << what << " output " << name;
  }
}

SessionOptions opts(bool reference, int threads, bool winograd = true) {
  SessionOptions o;
  o.reference_kernels = reference;
  o.threads = threads;
  o.winograd_convs = winograd;
  return o;
}

// opts() with lock_memory: what the mlock tests create their Sessions with.
SessionOptions locking_opts(int threads) {
  SessionOptions o = opts(false, threads);
  o.lock_memory = true;
  return o;
}

void compare_all(GraphBuilder (*make)(uint32_t), const char* tag) {
  GraphBuilder plain_g = make(5), packed_g = make(5);
  packed_g.pack_weights();
  LoadedImage plain = load_image(plain_g.finish());
  LoadedImage packed = load_image(packed_g.finish());
  ASSERT_TRUE(plain.status.ok()) << plain.status.message();
  ASSERT_TRUE(packed.status.ok()) << packed.status.message();
  const Outputs ref = run_once(*plain.model, plain_g, opts(true, 1));
  // Reference mode on the packed file unpacks the weights: the very same numbers.
  std::unique_ptr<Session> s;
  const Outputs ref_packed = run_once(*packed.model, packed_g, opts(true, 1), &s);
  EXPECT_EQ(ref_packed, ref) << tag;
  EXPECT_GT(s->converted_weight_bytes(), 0u);
  for (k::Isa isa : test::supported_isas()) {
    test::IsaGuard guard(isa);
    for (const LoadedImage* li : {&plain, &packed})
    for (const bool wino : {true, false}) {
      const bool is_packed = li == &packed;
      const GraphBuilder& g = is_packed ? packed_g : plain_g;
      const std::string what = std::string(tag) + " " + k::isa_name(isa) +
                               (is_packed ? " packed file" : " row-major file") +
                               (wino ? " winograd" : " direct");
      Outputs one = run_once(*li->model, g, opts(false, 1, wino), &s);
      expect_close(one, ref, what + " 1 thread");
      if (is_packed && std::string(tag) == "all_ops") {
        // A packed file converts nothing, except the 3x3 stride-1 convs' Winograd transform.
        if (wino) EXPECT_GT(s->converted_weight_bytes(), 0u) << what;
        else EXPECT_EQ(s->converted_weight_bytes(), 0u) << what;
      }
      if (!is_packed) {
        EXPECT_GT(s->converted_weight_bytes(), 0u);
      }
      const size_t extra1 = s->extra_scratch_bytes();
      for (int threads : {2, 3}) {
        EXPECT_EQ(run_once(*li->model, g, opts(false, threads, wino), &s), one)
            << what << ": " << threads << " threads differ from 1 thread";
        EXPECT_GE(s->extra_scratch_bytes(), extra1);
        EXPECT_EQ(s->threads(), threads);
      }
    }
  }
}

TEST(OptimizedBackend, AllOpsMatchReferenceEveryIsaAndThreadCount) { compare_all(all_ops, "all_ops"); }
TEST(OptimizedBackend, NarrowLayersFallBackAndMatch) { compare_all(narrow, "narrow"); }

// Two weights' bytes as the Session merges them: one range when b starts within the 64-byte
// alignment padding after a.
size_t span(const fb::Tensor& a, const fb::Tensor& b) {
  if (b.offset() <= a.offset() + a.size() + 64) return b.offset() + b.size() - a.offset();
  return a.size() + b.size();
}

// Weight slot `slot` of the model's first op, as the file holds it.
const fb::Tensor& first_op_weight(const Model& m, int slot) {
  const fb::Op& op = *m.graph().ops()->Get(0);
  return *m.graph().tensors()->Get(op.weights()->Get(slot));
}

// 3x3 stride-2 convs: with >= 64 input channels the optimized backend runs them as the
// stride-2 Winograd (conv_winograd_pays), its 25-plane U converted at create, or read in place
// where the file stores it (WinogradF2x3S2, the same bits), and never reads weight 0 in place;
// with 32 it keeps the direct convolution.
GraphBuilder downsample(uint32_t seed, int cin) {
  GraphBuilder g(seed);
  const int x = g.input("x", {cin, 9, 11});
  const int res = g.input("res", {20, 5, 6});
  g.mark_output(g.conv2d("down", x, 20, 3, 2, fb::Activation::LeakyReLU, res));
  return g;
}

TEST(OptimizedBackend, WideStrideTwoConvsRunAsWinogradAndMatchReference) {
  for (const int cin : {128, 64, 32}) {
    GraphBuilder g = downsample(21, cin);
    g.pack_weights();
    LoadedImage li = load_image(g.finish());
    ASSERT_TRUE(li.status.ok()) << li.status.message();
    const fb::Tensor& w0 = first_op_weight(*li.model, 0);
    const fb::Tensor& bias = first_op_weight(*li.model, 1);
    const bool wino = cin >= 64;
    const Outputs ref = run_once(*li.model, g, opts(true, 1));
    for (k::Isa isa : test::supported_isas()) {
      test::IsaGuard guard(isa);
      const std::string what = "cin " + std::to_string(cin) + " " + k::isa_name(isa);
      std::unique_ptr<Session> s;
      const Outputs one = run_once(*li.model, g, opts(false, 1), &s);
      expect_close(one, ref, what);
      // U: 25 planes of round_up(20, 12) x cin floats; the direct path converts nothing.
      EXPECT_EQ(s->converted_weight_bytes(), wino ? size_t(25) * 24 * cin * sizeof(float) : 0u) << what;
      EXPECT_EQ(s->mapped_weight_bytes_read(), wino ? bias.size() : w0.size() + bias.size()) << what;
      for (int threads : {2, 3})
        EXPECT_EQ(run_once(*li.model, g, opts(false, threads), &s), one) << what << ", " << threads << " threads";
      if (wino) {
        GraphBuilder gu = downsample(21, cin);
        gu.pack_weights();
        const int u = gu.add_winograd_u("down", 2);
        LoadedImage stored = load_image(gu.finish());
        ASSERT_TRUE(stored.status.ok()) << stored.status.message();
        EXPECT_EQ(run_once(*stored.model, gu, opts(false, 2), &s), one) << what << ", stored U";
        EXPECT_EQ(s->converted_weight_bytes(), 0u) << what << ", stored U";
        EXPECT_EQ(s->mapped_weight_bytes_read(),
                  span(first_op_weight(*stored.model, 1), *stored.model->graph().tensors()->Get(u)))
            << what << ", stored U";
        s.reset();  // the Session goes before its Model (stored), as model.h requires
      }
      const Outputs direct = run_once(*li.model, g, opts(false, 1, false), &s);
      expect_close(direct, ref, what + " direct");
      EXPECT_EQ(s->converted_weight_bytes(), 0u) << what << " direct";
      if (!wino) {
        EXPECT_EQ(direct, one) << what << ": the same kernel either way";
      }
    }
  }
}

// 3x3 stride-1 convs on a feature map of >= 64 4x4 tiles (32x32 here) run as F(4x4, 3x3)
// (conv_winograd_tile), its 36-plane U converted at create or read in place from the file
// (WinogradF4x3); a smaller map (28x28: 49 tiles) keeps F(2x2, 3x3). A file whose stored U is
// F(2x2, 3x3) on the wide map (an older converter's) runs that tile, converting nothing.
GraphBuilder wide_map(uint32_t seed, int side) {
  GraphBuilder g(seed);
  const int x = g.input("x", {16, side, side});
  g.mark_output(g.conv2d("conv", x, 20, 3, 1, fb::Activation::LeakyReLU));
  return g;
}

TEST(OptimizedBackend, WideFeatureMapsRunAsFourByFourWinogradAndMatchReference) {
  for (const int side : {32, 28}) {
    GraphBuilder g = wide_map(23, side);
    g.pack_weights();
    LoadedImage li = load_image(g.finish());
    ASSERT_TRUE(li.status.ok()) << li.status.message();
    const bool f4 = side == 32;
    const Outputs ref = run_once(*li.model, g, opts(true, 1));
    for (k::Isa isa : test::supported_isas()) {
      test::IsaGuard guard(isa);
      const std::string what = std::to_string(side) + "x" + std::to_string(side) + " " + k::isa_name(isa);
      std::unique_ptr<Session> s;
      const Outputs one = run_once(*li.model, g, opts(false, 1), &s);
      expect_close(one, ref, what);
      // U: 36 (16) planes of round_up(20, 12) x 16 floats.
      EXPECT_EQ(s->converted_weight_bytes(), size_t(f4 ? 36 : 16) * 24 * 16 * sizeof(float)) << what;
      for (int threads : {2, 3})
        EXPECT_EQ(run_once(*li.model, g, opts(false, threads), &s), one) << what << ", " << threads << " threads";
      for (const k::WinoTile tile : {k::WinoTile::k4x4, k::WinoTile::k2x2}) {
        GraphBuilder gu = wide_map(23, side);
        gu.pack_weights();
        const int u = gu.add_winograd_u("conv", 1, tile);
        LoadedImage stored = load_image(gu.finish());
        ASSERT_TRUE(stored.status.ok()) << stored.status.message();
        const std::string wu = what + (tile == k::WinoTile::k4x4 ? ", stored F(4x4) U" : ", stored F(2x2) U");
        const Outputs got = run_once(*stored.model, gu, opts(false, 2), &s);
        if ((tile == k::WinoTile::k4x4) == f4) EXPECT_EQ(got, one) << wu;  // the same kernel and U
        else expect_close(got, ref, wu);
        EXPECT_EQ(s->converted_weight_bytes(), 0u) << wu;
        EXPECT_EQ(s->mapped_weight_bytes_read(),
                  span(first_op_weight(*stored.model, 1), *stored.model->graph().tensors()->Get(u)))
            << wu;
        s.reset();  // the Session goes before its Model (stored), as model.h requires
      }
    }
  }
}

TEST(OptimizedBackend, PinnedSpinlessAndDenormalOptionsGiveTheSameResult) {
  GraphBuilder g = all_ops(9);
  g.pack_weights();
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok());
  const Outputs one = run_once(*li.model, g, opts(false, 1));
  SessionOptions o = opts(false, 2);
  o.pin_threads = true;
  o.first_cpu = 0;
  o.spin_us = 0;
  o.prefault = true;
  EXPECT_EQ(run_once(*li.model, g, o), one);
}

// ---- verification of packings ----
int tensor(const GraphBuilder& g, const std::string& name) {
  for (size_t i = 0; i < g.tensors.size(); ++i)
    if (g.tensors[i].name == name) return static_cast<int>(i);
  ADD_FAILURE() << "no tensor " << name;
  return 0;
}
void expect_rejected(GraphBuilder& g, const std::string& message) {
  LoadedImage li = load_image(g.finish());
  EXPECT_EQ(li.status.code(), StatusCode::kInvalidModel);
  EXPECT_EQ(li.status.message(), message);
}

TEST(OptimizedBackend, PackedSizesAndLayoutsAreVerified) {
  {  // unknown id
    GraphBuilder g = all_ops(1);
    g.pack_weights();
    g.tensors[tensor(g, "conv1.weight")].packing = format::kPackingWinogradF4x3 + 1;  // first unknown
    expect_rejected(g, "tensor 'conv1.weight' uses weight packing 6, which this runtime does not support");
  }
  {  // conv layout on a Linear weight (sizes consistent for the claimed layout)
    GraphBuilder g = all_ops(1);
    TensorSpec& w = g.tensors[tensor(g, "proj.weight")];  // [16, 8]: ceil(16/12)*12*8 floats
    w.packing = format::kPackingConvRowTile12;
    expect_rejected(g, "tensor 'proj.weight' has packing 2 (ConvRowTile12), which needs a shape of "
                       "rank 4 and a packed size below 2^62 bytes; its shape is [16,8]");
  }
  {  // GEMM layout on a conv weight: a legal tensor, the wrong kernel family for the op
    GraphBuilder g = all_ops(1);
    TensorSpec& w = g.tensors[tensor(g, "conv1.weight")];  // [20,3,3,3]
    w.packing = format::kPackingGemmPanel16;
    w.size_override = 32 * 27 * 4;
    w.values.resize(32 * 27);
    expect_rejected(g, "op 0 'conv1' (Conv2d): weight 0 'conv1.weight' has packing 1 (GemmPanel16), "
                       "but this op reads it as ConvRowTile12 or RowMajor");
  }
  {  // packed size wrong: the row-major size under a packed id
    GraphBuilder g = all_ops(1);
    g.tensors[tensor(g, "conv1.weight")].packing = format::kPackingConvRowTile12;
    expect_rejected(g, "tensor 'conv1.weight' has size 2160 bytes, but its shape in packing "
                       "ConvRowTile12 needs 2592");
  }
  {  // a bias is never packed
    GraphBuilder g = all_ops(1);
    TensorSpec& b = g.tensors[tensor(g, "proj.bias")];  // [16]: rank 1
    b.packing = format::kPackingGemmPanel16;
    expect_rejected(g, "tensor 'proj.bias' has packing 1 (GemmPanel16), which needs a shape of "
                       "rank >= 2 and a packed size below 2^62 bytes; its shape is [16]");
    GraphBuilder h = all_ops(1);
    TensorSpec& q = h.tensors[tensor(h, "query_embed")];  // [3,16] Weight read as op input
    q.packing = format::kPackingGemmPanel16;
    q.size_override = 16 * 16 * 4;
    q.values.resize(16 * 16);
    LoadedImage li = load_image(h.finish());
    EXPECT_NE(li.status.message().find("input 2 'query_embed' is a Weight with packing 1; op "
                                       "inputs must be RowMajor"), std::string::npos)
        << li.status.message();
  }
  {  // packed conv without its scratch
    GraphBuilder g = all_ops(1);
    g.pack_weights();
    g.ops[0].scratch = -1;
    LoadedImage li = load_image(g.finish());
    EXPECT_NE(li.status.message().find("op 0 'conv1' (Conv2d): needs a scratch tensor of"),
              std::string::npos) << li.status.message();
  }
  {  // packed layer weights at a width the packed attention cannot slice
    GraphBuilder g = narrow(1);
    int enc = -1;
    for (size_t i = 0; i < g.ops.size(); ++i) if (g.ops[i].name == "enc") enc = int(i);
    TensorSpec& w = g.tensors[g.ops[enc].weights[4]];  // linear1 [40, 24]
    std::vector<float> p(48 * 24);
    w.packing = format::kPackingGemmPanel16;
    w.size_override = static_cast<int64_t>(p.size() * 4);
    w.values = p;
    LoadedImage li = load_image(g.finish());
    EXPECT_NE(li.status.message().find("has packed weights but d_model 24 is not a multiple of 16"),
              std::string::npos) << li.status.message();
  }
}

// ---- real-time options ----
TEST(SessionRealTime, BudgetAndDeadline) {
  GraphBuilder g = all_ops(2);
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok());
  std::unique_ptr<Session> s;
  SessionOptions o;
  o.budget_ms = 1e4;  // generous default budget
  ASSERT_TRUE(Session::create(*li.model, o, &s).ok());
  RunStats rs;
  ASSERT_TRUE(s->run(&rs).ok());
  EXPECT_EQ(rs.budget_ms, 1e4);
  EXPECT_TRUE(rs.deadline_met);
  RunOptions tight;
  tight.budget_ms = 1e-9;  // no run makes a nanosecond-scale-free budget
  ASSERT_TRUE(s->run(tight, &rs).ok());  // a flag, not an error, by default
  EXPECT_FALSE(rs.deadline_met);
  EXPECT_EQ(rs.budget_ms, 1e-9);
  RunOptions none;
  none.budget_ms = 0;
  ASSERT_TRUE(s->run(none, &rs).ok());
  EXPECT_TRUE(rs.deadline_met);
  EXPECT_EQ(rs.budget_ms, 0);

  o.deadline_is_error = true;
  ASSERT_TRUE(Session::create(*li.model, o, &s).ok());
  Status st = s->run(tight, &rs);
  EXPECT_EQ(st.code(), StatusCode::kDeadlineExceeded);
  EXPECT_EQ(st.message(), "deadline missed");
  EXPECT_FALSE(rs.deadline_met);
  EXPECT_GT(rs.total_ms, 0);
  st = s->run(tight, nullptr);  // timed even without stats
  EXPECT_EQ(st.code(), StatusCode::kDeadlineExceeded);
  EXPECT_TRUE(s->run(&rs).ok());  // the default budget is met
}

TEST(SessionRealTime, WarmupReportsFirstAndSteadyAndLeavesTheArenaZeroed) {
  GraphBuilder g = all_ops(3);
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok());
  const Outputs cold = run_once(*li.model, g, opts(false, 1));
  SessionOptions o = opts(false, 2);
  o.warmup_runs = 4;
  std::unique_ptr<Session> s;
  const Outputs warm = run_once(*li.model, g, o, &s);
  EXPECT_EQ(warm, cold);
  const WarmupStats& w = s->warmup_stats();
  EXPECT_EQ(w.runs, 4);
  EXPECT_GT(w.first_ms, 0);
  EXPECT_GT(w.steady_ms, 0);
  ASSERT_TRUE(Session::create(*li.model, opts(false, 1), &s).ok());
  EXPECT_EQ(s->warmup_stats().runs, 0);
  // No input set after warm-up: inputs read as zeros again.
  size_t n = 0;
  o.warmup_runs = 1;
  ASSERT_TRUE(Session::create(*li.model, o, &s).ok());
  const float* img = s->input_data("img", &n);
  for (size_t i = 0; i < n; ++i) ASSERT_EQ(img[i], 0.0f);
}

TEST(SessionRealTime, LockMemory) {
  GraphBuilder g = all_ops(4);
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok());
  SessionOptions o = locking_opts(2);
  o.prefault = true;
  std::unique_ptr<Session> s;
  rlimit old{};
  ASSERT_EQ(getrlimit(RLIMIT_MEMLOCK, &old), 0);
  Status st = Session::create(*li.model, o, &s);
  // Small model: fits the default 8 MiB limit (or the process may lock freely).
  if (st.ok()) {
    EXPECT_TRUE(s->run().ok());
  } else {
    EXPECT_NE(st.message().find("RLIMIT_MEMLOCK"), std::string::npos) << st.message();
  }
  s.reset();
  // With no lockable memory at all the error names the limit (root has CAP_IPC_LOCK: skip).
  if (geteuid() == 0) GTEST_SKIP() << "root ignores RLIMIT_MEMLOCK";
  rlimit zero = old;
  zero.rlim_cur = 0;
  ASSERT_EQ(setrlimit(RLIMIT_MEMLOCK, &zero), 0);
  st = Session::create(*li.model, o, &s);
  ASSERT_EQ(setrlimit(RLIMIT_MEMLOCK, &old), 0);
  EXPECT_EQ(st.code(), StatusCode::kResourceExhausted);
  EXPECT_NE(st.message().find("mlock of the weights ("), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("raise RLIMIT_MEMLOCK (ulimit -l)"), std::string::npos);
}


// ---- converted weights shared by the Sessions of one Model (runtime/src/converted_weights.h) ----

// One 3x3 stride-1 conv, 64 -> 64 channels: its Winograd U is 16 x 72 x 64 floats (288 KiB),
// large next to everything else a Session of it allocates.
GraphBuilder wide_conv(uint32_t seed) {
  GraphBuilder g(seed);
  const int x = g.input("x", {64, 6, 6});
  g.mark_output(g.conv2d("conv", x, 64, 3, 1, fb::Activation::LeakyReLU));
  return g;
}

TEST(SharedConvertedWeights, SessionsOfOneModelShareOneCopy) {
  GraphBuilder g = all_ops(11);  // row-major file: packed copies and Winograd U are converted
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok());
  std::unique_ptr<Session> a, b, direct;
  const Outputs oa = run_once(*li.model, g, opts(false, 1), &a);
  ASSERT_GT(a->converted_weight_bytes(), 0u);
  EXPECT_EQ(a->shared_converted_weight_bytes(), 0u);
  // Another thread count reads the same bits: the same copies, and the same outputs.
  const Outputs ob = run_once(*li.model, g, opts(false, 2), &b);
  EXPECT_EQ(ob, oa);
  EXPECT_EQ(b->converted_weight_bytes(), a->converted_weight_bytes());
  EXPECT_EQ(a->shared_converted_weight_bytes(), a->converted_weight_bytes());
  EXPECT_EQ(b->shared_converted_weight_bytes(), b->converted_weight_bytes());
  // Without Winograd a Session shares the packed copies but has no U to share.
  run_once(*li.model, g, opts(false, 1, false), &direct);
  EXPECT_GT(direct->shared_converted_weight_bytes(), 0u);
  EXPECT_LT(direct->shared_converted_weight_bytes(), a->converted_weight_bytes());
  direct.reset();
  // The last holder keeps the copies alive (AddressSanitizer would flag a freed one).
  a.reset();
  EXPECT_EQ(b->shared_converted_weight_bytes(), 0u);
  ASSERT_TRUE(b->run().ok());
  EXPECT_EQ(outputs_of(*b, g), oa);
  // A new Session after all are gone converts again and still agrees.
  b.reset();
  EXPECT_EQ(run_once(*li.model, g, opts(false, 1)), oa);
}

TEST(SharedConvertedWeights, ConcurrentCreatesConvertOnceAndAgree) {
  GraphBuilder g = all_ops(12);
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok());
  const Outputs want = run_once(*li.model, g, opts(false, 1));
  std::unique_ptr<Session> s[4];
  Outputs got[4];
  std::vector<std::thread> threads;
  for (int i = 0; i < 4; ++i)
    threads.emplace_back([&, i] { got[i] = run_once(*li.model, g, opts(false, 1 + i % 2), &s[i]); });
  for (std::thread& t : threads) t.join();
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(s[i]) << i;
    EXPECT_EQ(got[i], want) << i;
    EXPECT_EQ(s[i]->shared_converted_weight_bytes(), s[i]->converted_weight_bytes()) << i;
  }
}

// VmLck of this process in bytes (Linux /proc), -1 if unknown.
long long locked_bytes() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmLck:", 0) == 0) return std::stoll(line.substr(6)) * 1024;
  return -1;
}

// munlock does not nest: before the locks were counted, destroying one of two locking Sessions
// unlocked the weights the other still runs on.
TEST(SharedConvertedWeights, LockMemoryCountsSharedLocks) {
  GraphBuilder g = wide_conv(13);
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok());
  const SessionOptions o = locking_opts(1);
  std::unique_ptr<Session> a, b;
  const Status st = Session::create(*li.model, o, &a);
  if (!st.ok()) GTEST_SKIP() << "cannot lock memory here: " << st.message();
  ASSERT_TRUE(Session::create(*li.model, o, &b).ok());
  ASSERT_GT(b->shared_converted_weight_bytes(), size_t(256) << 10);
  const long long both = locked_bytes();
  if (both < 0) GTEST_SKIP() << "no VmLck in /proc/self/status";
  // AddressSanitizer turns mlock into a no-op: nothing to count.
  if (both < static_cast<long long>(size_t(256) << 10)) GTEST_SKIP() << "mlock locks nothing here";
  a.reset();
  const long long with_b = locked_bytes();
  b.reset();
  const long long without = locked_bytes();
  // b's converted weights (all but a page at each end) were still locked after a went.
  EXPECT_GE(with_b - without, static_cast<long long>(size_t(256) << 10)) << with_b << " " << without;
}

}  // namespace
}  // namespace osmi::test

namespace osmi::test {
namespace {

// lock_memory and prefault cover the mapped weights the runs read and no others: not a weight
// converted at create (row-major conv weight for the packed kernels, packed weight for the
// reference ones), not a stored Winograd U the direct convolution does not use, not weight 0 of
// a conv that reads its stored U.
TEST(OptimizedBackend, LocksAndPrefaultsOnlyTheMappedWeightsItsRunsRead) {
  for (const bool packed : {false, true}) {
    GraphBuilder g = wide_conv(17);
    if (packed) g.pack_weights();
    const int u = g.add_winograd_u("conv");
    LoadedImage li = load_image(g.finish());
    ASSERT_TRUE(li.status.ok()) << li.status.message();
    const fb::Tensor& w0 = first_op_weight(*li.model, 0);
    const fb::Tensor& bias = first_op_weight(*li.model, 1);
    const fb::Tensor& ut = *li.model->graph().tensors()->Get(u);
    ASSERT_LT(w0.offset(), bias.offset());
    ASSERT_LT(bias.offset(), ut.offset());
    const std::string what = packed ? "packed file" : "row-major file";
    std::unique_ptr<Session> s;
    SessionOptions o = opts(true, 1);
    o.prefault = true;
    ASSERT_TRUE(Session::create(*li.model, o, &s).ok());
    EXPECT_EQ(s->mapped_weight_bytes_read(), packed ? bias.size() : span(w0, bias)) << what << ", reference";
    o = opts(false, 2);
    o.prefault = true;
    ASSERT_TRUE(Session::create(*li.model, o, &s).ok());
    EXPECT_EQ(s->mapped_weight_bytes_read(), span(bias, ut)) << what << ", Winograd";
    o.winograd_convs = false;
    ASSERT_TRUE(Session::create(*li.model, o, &s).ok());
    EXPECT_EQ(s->mapped_weight_bytes_read(), packed ? span(w0, bias) : bias.size()) << what << ", direct";
    EXPECT_LE(s->mapped_weight_bytes_read(), li.model->data_size() - ut.size()) << what;

    // And lock_memory locks no more: the arena, the session's scratch, the converted weight 0
    // and the bias, each rounded out to whole pages (at most 2 more each), not the U and the
    // row-major weight 0 in the file (440 KiB). AddressSanitizer makes mlock a no-op.
    if (packed) continue;
    const long long before = locked_bytes();
    if (before < 0) GTEST_SKIP() << "no VmLck in /proc/self/status";
    o.lock_memory = true;
    std::unique_ptr<Session> locked;
    const Status st = Session::create(*li.model, o, &locked);
    if (!st.ok()) GTEST_SKIP() << "cannot lock memory here: " << st.message();
    const size_t page = 4096, bound = locked->arena_bytes() + locked->extra_scratch_bytes() +
                                      locked->converted_weight_bytes() + locked->mapped_weight_bytes_read() +
                                      8 * 2 * page;
    EXPECT_LE(locked_bytes() - before, static_cast<long long>(bound)) << what;
  }
}

}  // namespace
}  // namespace osmi::test
