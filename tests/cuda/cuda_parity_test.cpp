// GPU tests of the CUDA backend (issue 9 item 3): parity with the CPU backend on the same file,
// FP32 and TF32, row-major and packed weights, the paper config when a converted paper model is
// given, no heap allocation per run, deterministic graph replays, per-stage timings. Without a
// visible device every test reports SKIPPED with the reason and the binary exits 77, which ctest
// reports as skipped (SKIP_RETURN_CODE), never as passed.
//
// Tolerances: |cuda - cpu| <= tol * (1 + max|cpu|) per output. FP32: 1e-4 (issue 9; the device
// sums in a different order than the CPU, O(K * FLT_EPSILON) apart). TF32 on the small models:
// 1e-2 (10-bit mantissa products, K <= 288, random weights in [-0.5, 0.5]). Paper config
// (OSMI_CUDA_PARITY_MODEL=path.osmi): vertices within 1e-3 (TF32) / 1e-4 (FP32), the issue's
// targets.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "alloc_counter.h"
#include "gpu_probe.h"
#include "osmi/session.h"
#include "test_models.h"

namespace osmi::test {
namespace {

std::string g_no_gpu;  // set in main

#define RETURN_IF_FAILED(expr)           \
  do {                                   \
    const Status status_ = (expr);       \
    if (!status_.ok()) return status_;   \
  } while (0)

#define SKIP_WITHOUT_GPU() \
  if (!g_no_gpu.empty()) GTEST_SKIP() << "no CUDA device visible: " << g_no_gpu

struct Outputs { std::vector<std::vector<float>> values; std::vector<std::string> names; };

Status run_once(const Model& m, Device device, CudaPrecision precision, Outputs* out,
                std::unique_ptr<Session>* keep = nullptr) {
  SessionOptions o;
  o.device = device;
  o.cuda_precision = precision;
  std::unique_ptr<Session> s;
  RETURN_IF_FAILED(Session::create(m, o, &s));
  // The device has its copy of the weights: lock_memory / prefault touch none of the host's.
  if (s->device() == Device::kCuda && s->mapped_weight_bytes_read() != 0)
    return Status(StatusCode::kInternal, "a CUDA session reads " + std::to_string(s->mapped_weight_bytes_read()) +
                                             " B of the host's mapped weights");
  uint32_t seed = 11;
  for (int32_t idx : *m.graph().inputs()) {
    const fb::Tensor& t = *m.graph().tensors()->Get(idx);
    std::mt19937 rng(seed++);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    std::vector<float> v(t.size() / sizeof(float));
    for (float& x : v) x = u(rng);
    RETURN_IF_FAILED(s->set_input(t.name()->str(), v.data(), v.size()));
  }
  RETURN_IF_FAILED(s->run());
  out->values.clear();
  out->names.clear();
  for (int32_t idx : *m.graph().outputs()) {
    const std::string name = m.graph().tensors()->Get(idx)->name()->str();
    size_t n = 0;
    const float* p = s->output_data(name, &n);
    out->values.emplace_back(p, p + n);
    out->names.push_back(name);
  }
  if (keep) *keep = std::move(s);
  return Status::Ok();
}

// Largest |a - b| / (1 + max|a|) over the outputs; NaN counts as infinite.
double worst_relative(const Outputs& a, const Outputs& b, std::string* which) {
  double worst = 0;
  for (size_t o = 0; o < a.values.size(); ++o) {
    double mx = 0, d = 0;
    for (float v : a.values[o]) mx = std::max(mx, std::fabs(static_cast<double>(v)));
    for (size_t i = 0; i < a.values[o].size(); ++i) {
      const double e = std::fabs(static_cast<double>(a.values[o][i]) - b.values[o][i]);
      d = std::max(d, std::isnan(e) ? INFINITY : e);
    }
    if (d / (1 + mx) > worst) {
      worst = d / (1 + mx);
      *which = a.names[o];
    }
  }
  return worst;
}

void expect_parity(const std::vector<uint8_t>& image, CudaPrecision p, double tol) {
  LoadedImage li = load_image(image);
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  Outputs cpu, gpu;
  ASSERT_TRUE(run_once(*li.model, Device::kCpu, p, &cpu).ok());
  const Status st = run_once(*li.model, Device::kCuda, p, &gpu);
  ASSERT_TRUE(st.ok()) << st.message();
  std::string which;
  EXPECT_LE(worst_relative(cpu, gpu, &which), tol) << "output " << which;
}

TEST(CudaParity, AllOpsRowMajorFp32) {
  SKIP_WITHOUT_GPU();
  expect_parity(cuda_all_ops(21).finish(), CudaPrecision::kFp32, 1e-4);
}
TEST(CudaParity, AllOpsPackedFp32) {
  SKIP_WITHOUT_GPU();
  GraphBuilder g = cuda_all_ops(22);
  g.pack_weights();
  expect_parity(g.finish(), CudaPrecision::kFp32, 1e-4);
}
TEST(CudaParity, AllOpsPackedTf32) {
  SKIP_WITHOUT_GPU();
  GraphBuilder g = cuda_all_ops(23);
  g.pack_weights();
  expect_parity(g.finish(), CudaPrecision::kTf32, 1e-2);
}
TEST(CudaParity, NarrowWidthFp32) {
  SKIP_WITHOUT_GPU();
  expect_parity(cuda_all_ops(24, 24).finish(), CudaPrecision::kFp32, 1e-4);
}
// Bigger GEMMs than the all-ops model: several 64 x 64 tiles and K slices, partial edge tiles.
TEST(CudaParity, MultiTileConvAndLinearFp32AndTf32) {
  SKIP_WITHOUT_GPU();
  for (CudaPrecision p : {CudaPrecision::kFp32, CudaPrecision::kTf32}) {
    GraphBuilder g(31);
    const int x = g.input("x", {19, 37, 29});
    const int c = g.conv2d("c3", x, 70, 3, 1, fb::Activation::LeakyReLU);
    const int d = g.conv2d("c3s2", c, 36, 3, 2, fb::Activation::LeakyReLU);
    const int t = g.to_tokens("tok", d);
    const int l = g.linear("lin", t, 130, fb::Activation::ReLU);
    const int e = g.encoder("enc", g.linear("lin2", l, 64), 2, 96);
    g.mark_output(d);
    g.mark_output(l);
    g.mark_output(e);
    g.pack_weights();
    expect_parity(g.finish(), p, p == CudaPrecision::kFp32 ? 1e-4 : 1e-2);
  }
}

// The paper config (issue 9 item 3): a converted paper model given by path.
TEST(CudaParity, PaperConfigVertices) {
  SKIP_WITHOUT_GPU();
  const char* path = std::getenv("OSMI_CUDA_PARITY_MODEL");
  if (!path || !*path) GTEST_SKIP() << "set OSMI_CUDA_PARITY_MODEL to a paper-config .osmi (docs/cuda.md)";
  std::unique_ptr<Model> m;
  const Status ls = Model::load(path, LoadOptions{}, &m);
  ASSERT_TRUE(ls.ok()) << ls.message();
  Outputs cpu, fp32, tf32;
  ASSERT_TRUE(run_once(*m, Device::kCpu, CudaPrecision::kFp32, &cpu).ok());
  Status st = run_once(*m, Device::kCuda, CudaPrecision::kFp32, &fp32);
  ASSERT_TRUE(st.ok()) << st.message();
  st = run_once(*m, Device::kCuda, CudaPrecision::kTf32, &tf32);
  ASSERT_TRUE(st.ok()) << st.message();
  for (size_t o = 0; o < cpu.names.size(); ++o) {
    if (cpu.names[o] != "vertices") continue;
    double d32 = 0, dtf = 0;
    for (size_t i = 0; i < cpu.values[o].size(); ++i) {
      d32 = std::max(d32, static_cast<double>(std::fabs(cpu.values[o][i] - fp32.values[o][i])));
      dtf = std::max(dtf, static_cast<double>(std::fabs(cpu.values[o][i] - tf32.values[o][i])));
    }
    std::printf("paper vertices max|cuda - cpu|: fp32 %.3g, tf32 %.3g\n", d32, dtf);
    EXPECT_LE(d32, 1e-4);
    EXPECT_LE(dtf, 1e-3);
    return;
  }
  FAIL() << "the model has no 'vertices' output";
}

TEST(CudaSession, RunAllocatesNothingAndReplaysDeterministically) {
  SKIP_WITHOUT_GPU();
  GraphBuilder g = cuda_all_ops(41);
  g.pack_weights();
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok());
  Outputs first;
  std::unique_ptr<Session> s;
  ASSERT_TRUE(run_once(*li.model, Device::kCuda, CudaPrecision::kTf32, &first, &s).ok());
  EXPECT_EQ(s->device(), Device::kCuda);
  RunStats rs;
  g_allocations = 0;
  g_counting = true;
  const Status a = s->run(&rs);
  const Status b = s->run();
  g_counting = false;
  ASSERT_TRUE(a.ok()) << a.message();
  ASSERT_TRUE(b.ok()) << b.message();
  EXPECT_EQ(g_allocations.load(), 0);
  for (size_t o = 0; o < first.names.size(); ++o) {
    size_t n = 0;
    const float* p = s->output_data(first.names[o], &n);
    ASSERT_EQ(n, first.values[o].size());
    for (size_t i = 0; i < n; ++i) ASSERT_EQ(p[i], first.values[o][i]) << first.names[o] << "[" << i << "]";
  }
  double stages = 0;
  for (double t : rs.stage_ms) {
    EXPECT_GE(t, 0);
    stages += t;
  }
  EXPECT_GT(rs.total_ms, 0);
  EXPECT_LE(stages, rs.total_ms + 1e-3);  // device time of the stages fits in the wall time
}

}  // namespace
}  // namespace osmi::test

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  osmi::test::g_no_gpu = osmi::test::no_gpu_reason();
  const int rc = RUN_ALL_TESTS();
  // Nothing ran on a GPU: 77 makes ctest report SKIPPED instead of Passed.
  return rc == 0 && !osmi::test::g_no_gpu.empty() ? 77 : rc;
}
