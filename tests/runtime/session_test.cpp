// Session execution: models built with GraphBuilder run through the CPU backend in reference mode
// (SessionOptions::reference_kernels) and are compared with direct calls of the same reference
// kernels on the same weights. The runtime adds no arithmetic of its own, so the expected
// tolerance is zero (bit-identical). The optimized (default) mode is compared with reference
// mode in optimized_backend_test.cpp.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <random>

#include "graph_builder.h"
#include "osmi/container_writer.h"
#include "osmi/kernels/reference.h"
#include "osmi/session.h"

namespace osmi::test {
namespace {

namespace k = osmi::kernels;

std::vector<float> random_vec(size_t n, uint32_t seed, float scale = 1.0f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-scale, scale);
  std::vector<float> v(n);
  for (float& x : v) x = u(rng);
  return v;
}

SessionOptions reference_options() {
  SessionOptions o;
  o.reference_kernels = true;
  return o;
}

std::unique_ptr<Session> make_session(const Model& m, SessionOptions opts = reference_options()) {
  std::unique_ptr<Session> s;
  const Status st = Session::create(m, opts, &s);
  EXPECT_TRUE(st.ok()) << st.message();
  return s;
}

void expect_bit_identical(const float* got, const std::vector<float>& want, size_t count) {
  ASSERT_NE(got, nullptr);
  ASSERT_EQ(count, want.size());
  for (size_t i = 0; i < count; ++i) {
    ASSERT_EQ(got[i], want[i]) << "element " << i;
  }
}
// Output `name` of `s` equals `want` bit for bit.
void expect_output(const Session& s, const char* name, const std::vector<float>& want) {
  size_t count = 0;
  const float* got = s.output_data(name, &count);
  expect_bit_identical(got, want, count);
}

// Conv2d(LeakyReLU) -> Conv2d(stride 2, ReLU, residual) -> AvgPool -> ToTokens -> Linear -> LayerNorm
struct ConvChain {
  GraphBuilder g{7};
  int img, c1, res, c2, pool, tok, lin, ln;
  ConvChain() {
    img = g.input("img", {3, 8, 8});
    c1 = g.conv2d("conv1", img, 4, 3, 1, fb::Activation::LeakyReLU);
    res = g.input("res", {4, 4, 4});
    c2 = g.conv2d("conv2", c1, 4, 3, 2, fb::Activation::ReLU, res);
    pool = g.avgpool("pool", c2);
    tok = g.to_tokens("tokens", pool);
    lin = g.linear("proj", tok, 6, fb::Activation::None);
    ln = g.layernorm("norm", lin);
    g.mark_output(ln);
  }
  std::vector<float> reference(const std::vector<float>& x, const std::vector<float>& r) const {
    std::vector<float> y1(4 * 8 * 8), y2(4 * 4 * 4), p(4 * 2 * 2), t(4 * 4), l(4 * 6), out(4 * 6);
    const auto w = [&](int op, int i) { return g.values(g.ops[op].weights[i]); };
    k::conv2d_ref({3, 8, 8, 4, 3, 1}, x.data(), w(0, 0), w(0, 1), nullptr, k::Act::LeakyReLU, 0.1f, y1.data());
    k::conv2d_ref({4, 8, 8, 4, 3, 2}, y1.data(), w(1, 0), w(1, 1), r.data(), k::Act::ReLU, 0.1f, y2.data());
    k::avgpool2x2_ref(4, 4, 4, y2.data(), p.data());
    k::nchw_to_tokens_ref(4, 4, p.data(), t.data());
    k::linear_ref(4, 4, 6, t.data(), w(4, 0), w(4, 1), nullptr, k::Act::None, 0.1f, l.data());
    k::layernorm_ref(4, 6, l.data(), nullptr, w(5, 0), w(5, 1), 1e-5f, out.data());
    return out;
  }
};

TEST(Session, ConvChainMatchesReferenceKernels) {
  ConvChain chain;
  LoadedImage li = load_image(chain.g.finish());
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  auto s = make_session(*li.model);
  const auto x = random_vec(3 * 8 * 8, 1), r = random_vec(4 * 4 * 4, 2);
  ASSERT_TRUE(s->set_input("img", x.data(), x.size()).ok());
  ASSERT_TRUE(s->set_input("res", r.data(), r.size()).ok());
  RunStats stats;
  ASSERT_TRUE(s->run(&stats).ok());
  size_t n = 0;
  const float* y = s->output_data("norm.out", &n);
  ASSERT_NE(y, nullptr);
  expect_bit_identical(y, chain.reference(x, r), n);
  // Running again on the same inputs gives the same bits (no state carried between runs).
  ASSERT_TRUE(s->run().ok());
  expect_output(*s, "norm.out", chain.reference(x, r));
}

TEST(Session, LoadFromFileMatchesInMemory) {
  ConvChain chain;
  const auto image = chain.g.finish();
  const std::string path = testing::TempDir() + "/osmi_session_chain.osmi";
  {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    ASSERT_NE(f, nullptr);
    ASSERT_EQ(std::fwrite(image.data(), 1, image.size(), f), image.size());
    std::fclose(f);
  }
  std::unique_ptr<Model> m;
  const Status st = Model::load(path, {}, &m);
  ASSERT_TRUE(st.ok()) << st.message();
  EXPECT_EQ(m->file_size(), image.size());
  EXPECT_EQ(reinterpret_cast<uintptr_t>(m->data_section()) % 64, 0u);
  auto s = make_session(*m);
  const auto x = random_vec(3 * 8 * 8, 1), r = random_vec(4 * 4 * 4, 2);
  ASSERT_TRUE(s->set_input("img", x.data(), x.size()).ok());
  ASSERT_TRUE(s->set_input("res", r.data(), r.size()).ok());
  ASSERT_TRUE(s->run().ok());
  expect_output(*s, "norm.out", chain.reference(x, r));
  std::remove(path.c_str());
}

// Encoder layer (with pos) feeding a decoder layer as memory (with query/memory pos), plus a
// stand-alone MHA with memory length 1 (the SBAE case) and length 7.
TEST(Session, TransformerLayersMatchReferenceKernels) {
  GraphBuilder g(11);
  const int e = 16, heads = 4, ff = 24;
  const int x = g.input("x", {6, e}), pos = g.input("pos", {6, e});
  const int tgt = g.input("tgt", {3, e}), qpos = g.input("qpos", {3, e});
  const int mem1 = g.input("mem1", {1, e}), mem7 = g.input("mem7", {7, e});
  const int enc = g.encoder("enc", x, heads, ff, pos);
  const int dec = g.decoder("dec", tgt, enc, heads, ff, qpos, pos);
  const int a1 = g.mha("mha1", tgt, mem1, heads);
  const int a7 = g.mha("mha7", tgt, mem7, heads, qpos, -1);
  g.mark_output(dec);
  g.mark_output(a1);
  g.mark_output(a7);
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  auto s = make_session(*li.model);

  std::vector<std::vector<float>> in;
  const char* names[] = {"x", "pos", "tgt", "qpos", "mem1", "mem7"};
  const size_t sizes[] = {6 * e, 6 * e, 3 * e, 3 * e, 1 * e, 7 * e};
  for (int i = 0; i < 6; ++i) {
    in.push_back(random_vec(sizes[i], 100 + i));
    ASSERT_TRUE(s->set_input(names[i], in[i].data(), in[i].size()).ok());
  }
  ASSERT_TRUE(s->run().ok());

  const auto w = [&](int op, int i) { return g.values(g.ops[op].weights[i]); };
  auto mha_w = [&](int op, int first) {
    return k::MhaWeights{w(op, first), w(op, first + 1), w(op, first + 2), w(op, first + 3)};
  };
  auto ffn_w = [&](int op, int first) {
    return k::FfnNormWeights{w(op, first), w(op, first + 1), w(op, first + 2), w(op, first + 3)};
  };
  auto ln_w = [&](int op, int first) { return k::LnWeights{w(op, first), w(op, first + 1)}; };

  std::vector<float> enc_out(6 * e), dec_out(3 * e), o1(3 * e), o7(3 * e);
  std::vector<float> scr(std::max({k::encoder_layer_scratch_floats(6, e, heads, ff),
                                   k::decoder_layer_scratch_floats(3, 6, e, heads, ff),
                                   k::mha_scratch_floats({3, 7, e, heads})}));
  k::encoder_layer_ref(6, e, heads, ff, 1e-5f, {mha_w(0, 0), ffn_w(0, 4), ln_w(0, 8), ln_w(0, 10)},
                       in[0].data(), in[1].data(), enc_out.data(), scr.data());
  k::decoder_layer_ref(3, 6, e, heads, ff, 1e-5f,
                       {mha_w(1, 0), mha_w(1, 4), ffn_w(1, 8), ln_w(1, 12), ln_w(1, 14), ln_w(1, 16)},
                       in[2].data(), enc_out.data(), in[3].data(), in[1].data(), dec_out.data(),
                       scr.data());
  k::mha_ref({3, 1, e, heads}, mha_w(2, 0), in[2].data(), nullptr, in[4].data(), nullptr, o1.data(), scr.data());
  k::mha_ref({3, 7, e, heads}, mha_w(3, 0), in[2].data(), in[3].data(), in[5].data(), nullptr, o7.data(), scr.data());

  expect_output(*s, "dec.out", dec_out);
  expect_output(*s, "mha1.out", o1);
  expect_output(*s, "mha7.out", o7);
}

// Concat, GroupNorm, Sigmoid, SinePosEnc2D, MaxOverAxis, Linear with residual and no bias,
// Sinkhorn: every remaining op type in one graph.
TEST(Session, RemainingOpsMatchReferenceKernels) {
  GraphBuilder g(5);
  const int a = g.input("a", {4, 8}), b = g.input("b", {4, 6});
  const int cat = g.concat("cat", {a, b}, 1);                       // [4,14]
  const int pe = g.posenc("pe", 2, 2, 8);                           // [4,16]
  const int lin = g.linear("lin", cat, 16, fb::Activation::LeakyReLU, false, pe);
  const int gn = g.groupnorm_tokens("gn", lin, 4);
  const int sig = g.sigmoid("sig", gn);
  const int mx = g.max_over_axis("mx", sig, 0);                     // [16]
  const int src = g.input("src", {5, 2}), dst = g.input("dst", {4, 2});
  const int ot = g.sinkhorn("ot", src, dst, 0.05);
  g.mark_output(mx);
  g.mark_output(ot);
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  auto s = make_session(*li.model);
  const auto va = random_vec(32, 1), vb = random_vec(24, 2);
  auto vs = random_vec(10, 3), vd = random_vec(8, 4);
  ASSERT_TRUE(s->set_input("a", va.data(), va.size()).ok());
  ASSERT_TRUE(s->set_input("b", vb.data(), vb.size()).ok());
  ASSERT_TRUE(s->set_input("src", vs.data(), vs.size()).ok());
  ASSERT_TRUE(s->set_input("dst", vd.data(), vd.size()).ok());
  ASSERT_TRUE(s->run().ok());

  std::vector<float> catv(4 * 14), pev(4 * 16), linv(4 * 16), gnv(4 * 16), sigv(4 * 16), mxv(16);
  const float* xs[] = {va.data(), vb.data()};
  const size_t inner[] = {8, 6};
  k::concat_ref(2, xs, inner, 4, catv.data());
  k::sine_posenc2d_ref(2, 2, 8, 10000.0f, 6.283185307179586f, 1e-6f, pev.data());
  k::linear_ref(4, 14, 16, catv.data(), g.values(g.ops[2].weights[0]), nullptr, pev.data(),
                k::Act::LeakyReLU, 0.1f, linv.data());
  k::groupnorm_tokens_ref(4, 16, 4, linv.data(), g.values(g.ops[3].weights[0]),
                          g.values(g.ops[3].weights[1]), 1e-5f, gnv.data());
  k::sigmoid_ref(64, gnv.data(), sigv.data());
  k::max_over_axis_ref(4, 16, 0, sigv.data(), mxv.data());
  expect_output(*s, "mx.out", mxv);

  std::vector<double> ds(vs.begin(), vs.end()), dd(vd.begin(), vd.end());
  std::vector<double> scr(k::sinkhorn_points_scratch_doubles(5, 4));
  const auto r = k::sinkhorn_points_ref(5, ds.data(), 4, dd.data(), 0.05, 1000, 1e-9, scr.data());
  expect_output(*s, "ot.out", {static_cast<float>(r.cost)});
}

TEST(Session, SetInputRejectsBadValuesNamingTheInput) {
  ConvChain chain;
  LoadedImage li = load_image(chain.g.finish());
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  auto s = make_session(*li.model);
  auto x = random_vec(192, 1);
  x[3] = std::numeric_limits<float>::quiet_NaN();
  Status st = s->set_input("img", x.data(), x.size());
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), "input 'img' has NaN at index 3");
  x[3] = 0;
  x[191] = -std::numeric_limits<float>::infinity();
  EXPECT_EQ(s->set_input("img", x.data(), x.size()).message(), "input 'img' has Inf at index 191");
  EXPECT_EQ(s->set_input("img", x.data(), 5).message(), "input 'img' expects 192 floats, got 5");
  EXPECT_EQ(s->set_input("nope", x.data(), 5).message(), "'nope' is not a model input");
  EXPECT_EQ(s->set_input("conv1.out", x.data(), 5).message(), "'conv1.out' is not a model input");
  EXPECT_EQ(s->output_data("img", nullptr), nullptr);
  EXPECT_EQ(s->output_data("nope", nullptr), nullptr);
  size_t n = 0;
  EXPECT_NE(s->input_data("img", &n), nullptr);
  EXPECT_EQ(n, 192u);
}

TEST(Session, InputDataViewWritesTheInput) {
  ConvChain chain;
  LoadedImage li = load_image(chain.g.finish());
  ASSERT_TRUE(li.status.ok());
  auto a = make_session(*li.model), b = make_session(*li.model);  // two sessions share a model
  const auto x = random_vec(192, 9), r = random_vec(64, 10);
  ASSERT_TRUE(a->set_input("img", x.data(), x.size()).ok());
  ASSERT_TRUE(a->set_input("res", r.data(), r.size()).ok());
  size_t n = 0;
  float* img = b->input_data("img", &n);
  std::memcpy(img, x.data(), n * 4);
  float* res = b->input_data("res", &n);
  std::memcpy(res, r.data(), n * 4);
  ASSERT_TRUE(a->run().ok());
  ASSERT_TRUE(b->run().ok());
  const float* ya = a->output_data("norm.out", &n);
  EXPECT_EQ(std::memcmp(ya, b->output_data("norm.out", nullptr), n * 4), 0);
}

TEST(Session, CallerArenaTooSmallMisalignedAndExact) {
  ConvChain chain;
  LoadedImage li = load_image(chain.g.finish());
  ASSERT_TRUE(li.status.ok());
  const size_t need = li.model->arena_bytes();
  EXPECT_EQ(need % 64, 0u);
  EXPECT_GE(need, chain.g.arena_bytes + 64);  // plan + over-read pad
  void* buf = std::aligned_alloc(64, need + 64);
  SessionOptions o = reference_options();
  o.arena = buf;
  o.arena_size = need - 1;
  std::unique_ptr<Session> s;
  Status st = Session::create(*li.model, o, &s);
  EXPECT_EQ(st.code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(st.message(), "need " + std::to_string(need) + " bytes, have " + std::to_string(need - 1));

  o.arena = static_cast<char*>(buf) + 4;
  o.arena_size = need;
  st = Session::create(*li.model, o, &s);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), "caller arena is not 64-byte aligned");

  // A size without a buffer was silently ignored (the Session allocated its own).
  o.arena = nullptr;
  EXPECT_EQ(Session::create(*li.model, o, &s).message(), "arena_size is set but arena is null (give both, or neither)");
  o.arena_size = 0;
  o.cuda_precision = static_cast<CudaPrecision>(9);
  EXPECT_EQ(Session::create(*li.model, o, &s).message(), "cuda_precision 9 is not a CudaPrecision");
  o.cuda_precision = CudaPrecision::kTf32;

  o.arena = buf;
  o.arena_size = need;
  st = Session::create(*li.model, o, &s);
  ASSERT_TRUE(st.ok()) << st.message();
  EXPECT_EQ(s->arena_bytes(), need);
  const auto x = random_vec(192, 1), r = random_vec(64, 2);
  ASSERT_TRUE(s->set_input("img", x.data(), x.size()).ok());
  ASSERT_TRUE(s->set_input("res", r.data(), r.size()).ok());
  ASSERT_TRUE(s->run().ok());
  size_t n = 0;
  const float* y = s->output_data("norm.out", &n);
  EXPECT_GE(reinterpret_cast<const char*>(y), static_cast<char*>(buf));
  EXPECT_LT(reinterpret_cast<const char*>(y), static_cast<char*>(buf) + need);
  expect_bit_identical(y, chain.reference(x, r), n);
  s.reset();
  std::free(buf);
}

TEST(Session, OptionsValidation) {
  ConvChain chain;
  LoadedImage li = load_image(chain.g.finish());
  ASSERT_TRUE(li.status.ok());
  std::unique_ptr<Session> s;
  SessionOptions o;
  o.threads = 0;
  Status st = Session::create(*li.model, o, &s);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), "threads must be >= 1, got 0");
  o.threads = 4;
  EXPECT_TRUE(Session::create(*li.model, o, &s).ok());
  o.reference_kernels = true;  // the reference kernels are single-threaded
  st = Session::create(*li.model, o, &s);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), "reference_kernels are single-threaded; use threads = 1 (got 4)");
  o.reference_kernels = false;
  o.threads = 1;
  o.spin_us = -1;
  EXPECT_EQ(Session::create(*li.model, o, &s).message(), "spin_us must be >= 0, got -1");
  o.spin_us = 0;
  o.warmup_runs = -2;
  EXPECT_EQ(Session::create(*li.model, o, &s).message(), "warmup_runs must be >= 0, got -2");
  o.warmup_runs = 0;
  o.budget_ms = -1;
  EXPECT_EQ(Session::create(*li.model, o, &s).message(), "budget_ms must be a finite number >= 0");
  o.budget_ms = 0;
  o.device = Device::kCuda;
  st = Session::create(*li.model, o, &s);
#ifdef OSMI_HAVE_CUDA
  // Built with CUDA: either a device is there (the session works) or create names why not.
  if (!st.ok()) {
    EXPECT_EQ(st.message().rfind("no CUDA device visible: ", 0), 0u) << st.message();
  }
#else
  EXPECT_EQ(st.code(), StatusCode::kUnimplemented);
  EXPECT_EQ(st.message(), "CUDA backend not built");
#endif
  o.device = Device::kAuto;
  EXPECT_TRUE(Session::create(*li.model, o, &s).ok());
}

TEST(Session, RunStatsAccumulatePerStage) {
  ConvChain chain;
  LoadedImage li = load_image(chain.g.finish());
  ASSERT_TRUE(li.status.ok());
  auto s = make_session(*li.model);
  RunStats st;
  st.stage_ms[int(fb::Stage::Otvp)] = 123;  // stale values must be cleared by run
  ASSERT_TRUE(s->run(&st).ok());
  double sum = 0;
  for (double v : st.stage_ms) {
    EXPECT_GE(v, 0);
    sum += v;
  }
  EXPECT_EQ(st.stage_ms[int(fb::Stage::Otvp)], 0);  // no Otvp op in this graph
  EXPECT_GT(st.stage_ms[int(fb::Stage::DarknetImg)], 0);
  EXPECT_NEAR(sum, st.total_ms, 1e-6 + 1e-9 * st.total_ms);
}

TEST(Session, StageNames) {
  EXPECT_STREQ(stage_name(0), "darknet_img");
  EXPECT_STREQ(stage_name(1), "darknet_seg");
  EXPECT_STREQ(stage_name(2), "fusion");
  EXPECT_STREQ(stage_name(3), "language");
  EXPECT_STREQ(stage_name(4), "sbae");
  EXPECT_STREQ(stage_name(5), "otvp");
  EXPECT_STREQ(stage_name(6), "other");
  EXPECT_STREQ(stage_name(7), "unknown");
  EXPECT_STREQ(stage_name(-1), "unknown");
  static_assert(kNumStages == int(fb::Stage::MAX) + 1);
}

}  // namespace
}  // namespace osmi::test

namespace osmi::test {
namespace {

// GroupNorm in NCHW layout, Fill, Concat along axis 0 of [C,H,W] maps, and a Weight constant
// used directly as an op input.
TEST(Session, GroupNormNchwFillConcatAxis0AndWeightInput) {
  GraphBuilder g(9);
  const int x = g.input("x", {4, 3, 3});
  const int gamma = g.weight("gn.weight", {4}), beta = g.weight("gn.bias", {4});
  const int gn = g.activation("gn.out", {4, 3, 3});
  OpSpec gn_op("gn", fb::OpOptions::GroupNormOptions, [](flatbuffers::FlatBufferBuilder& f) {
    return fb::CreateGroupNormOptions(f, 2, 1e-5f, fb::Layout::NCHW).Union();
  });
  gn_op.inputs = {x};
  gn_op.outputs = {gn};
  gn_op.weights = {gamma, beta};
  g.add_op(std::move(gn_op));
  const int filled = g.activation("fill.out", {1, 3, 3});
  OpSpec fill("fill", fb::OpOptions::FillOptions, [](flatbuffers::FlatBufferBuilder& f) {
    return fb::CreateFillOptions(f, 2.5f).Union();
  });
  fill.outputs = {filled};
  g.add_op(std::move(fill));
  const int constant = g.weight("const", {2, 3, 3});
  const int cat = g.concat("cat", {gn, filled, constant}, 0);  // [7,3,3]
  g.mark_output(cat);
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  auto s = make_session(*li.model);
  const auto xv = random_vec(36, 5);
  ASSERT_TRUE(s->set_input("x", xv.data(), xv.size()).ok());
  ASSERT_TRUE(s->run().ok());

  std::vector<float> want(7 * 9);
  k::groupnorm_nchw_ref(4, 9, 2, xv.data(), g.values(gamma), g.values(beta), 1e-5f, want.data());
  for (int i = 36; i < 45; ++i) want[i] = 2.5f;
  std::memcpy(want.data() + 45, g.values(constant), 18 * sizeof(float));
  expect_output(*s, "cat.out", want);
}

}  // namespace
}  // namespace osmi::test
