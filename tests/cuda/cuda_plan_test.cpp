// Host-side logic of the CUDA backend, tested without a GPU (issue 9 item 5): the packed-weight
// index math the device kernels read through, the plan binding (run on the host through
// plan_interpreter and compared with the CPU backend), the launch configurations, the CUDA-graph
// stage marks and the pinned-page ranges.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <new>
#include <random>
#include <string>
#include <vector>

#include "cuda/cuda_plan.h"
#include "cuda/launch_config.h"
#include "cuda/packed_index.h"
#include "osmi/kernels/conv.h"
#include "osmi/kernels/gemm.h"
#include "osmi/session.h"
#include "plan_interpreter.h"
#include "test_models.h"
#include "../common/random_floats.h"

namespace osmi::test {
namespace {

namespace k = osmi::kernels;
using cuda::packed_index;

using osmi::test::random_floats;

// Reading a GemmPanel16 weight (kernels::pack_weight_nk) through packed_index gives back every
// row-major element exactly, for row counts that are and are not multiples of 16.
TEST(CudaPackedIndex, GemmPanel16ReproducesRowMajor) {
  for (int n : {1, 15, 16, 17, 48, 50}) {
    for (int kk : {1, 7, 16, 33}) {
      const std::vector<float> w = random_floats(static_cast<size_t>(n) * kk, n * 100 + kk);
      std::vector<float> packed(k::packed_weight_floats(n, kk), NAN);
      k::pack_weight_nk(n, kk, w.data(), packed.data());
      for (int r = 0; r < n; ++r)
        for (int c = 0; c < kk; ++c) {
          const size_t i = packed_index(cuda::kGemmPanel16, r, c, kk);
          ASSERT_LT(i, packed.size());
          ASSERT_EQ(packed[i], w[static_cast<size_t>(r) * kk + c]) << "n " << n << " k " << kk << " r " << r << " c " << c;
        }
    }
  }
}

TEST(CudaPackedIndex, ConvRowTile12ReproducesRowMajor) {
  for (int cout : {1, 11, 12, 13, 20, 36}) {
    for (int ksz : {1, 3}) {
      for (int cin : {1, 3, 8}) {
        const k::Conv2dShape s{cin, 5, 5, cout, ksz, 1};
        const int per_row = cin * ksz * ksz;
        const std::vector<float> w = random_floats(static_cast<size_t>(cout) * per_row, cout * 31 + cin);
        std::vector<float> packed(k::conv_weight_floats(s), NAN);
        k::pack_conv_weight(s, w.data(), packed.data());
        for (int r = 0; r < cout; ++r)
          for (int c = 0; c < per_row; ++c) {
            const size_t i = packed_index(cuda::kConvRowTile12, r, c, per_row);
            ASSERT_LT(i, packed.size());
            ASSERT_EQ(packed[i], w[static_cast<size_t>(r) * per_row + c]) << "cout " << cout << " r " << r << " c " << c;
          }
      }
    }
  }
}

TEST(CudaPackedIndex, RowMajorIsIdentity) {
  EXPECT_EQ(packed_index(cuda::kRowMajor, 3, 5, 7), 3u * 7 + 5);
}

// Runs the model on the CPU backend (reference kernels) and through the CUDA plan on the host;
// returns the largest |difference| relative to 1 + max|cpu| over all outputs.
double plan_vs_cpu(const std::vector<uint8_t>& image, cuda::Plan* plan_out = nullptr) {
  LoadedImage li = load_image(image);
  EXPECT_TRUE(li.status.ok()) << li.status.message();
  if (!li.status.ok()) return INFINITY;
  const Model& m = *li.model;
  SessionOptions so;
  so.reference_kernels = true;
  std::unique_ptr<Session> s;
  const Status st = Session::create(m, so, &s);
  EXPECT_TRUE(st.ok()) << st.message();
  if (!st.ok()) return INFINITY;
  // Host "device": an arena, the mapped weights, a scratch of the plan's size.
  const size_t arena_bytes = m.arena_bytes();
  std::unique_ptr<unsigned char[]> arena(new unsigned char[arena_bytes + 64]());
  unsigned char* a = arena.get() + (64 - reinterpret_cast<uintptr_t>(arena.get()) % 64) % 64;
  const auto* tensors = m.graph().tensors();
  uint32_t seed = 7;
  for (int32_t idx : *m.graph().inputs()) {
    const fb::Tensor& t = *tensors->Get(idx);
    const std::vector<float> v = random_floats(t.size() / sizeof(float), seed++);
    EXPECT_TRUE(s->set_input(t.name()->str(), v.data(), v.size()).ok());
    std::memcpy(a + t.offset(), v.data(), t.size());
  }
  EXPECT_TRUE(s->run().ok());
  // As the backend does: bind against null bases to learn the scratch and the weight prefix,
  // then "upload" exactly that prefix (a buffer of that size, so an ASan build catches a step
  // reading past it) and bind again.
  cuda::Plan plan;
  Status ps = cuda::build_plan(m, {}, &plan);
  EXPECT_TRUE(ps.ok()) << ps.message();
  const size_t need = plan.scratch_bytes, weight_bytes = plan.weight_bytes;
  EXPECT_LE(weight_bytes, m.data_size());
  std::vector<double> scratch((need + 7) / 8 + 1, NAN);
  std::vector<double> device_weights((weight_bytes + 7) / 8);
  std::memcpy(device_weights.data(), m.data_section(), std::min<size_t>(weight_bytes, m.data_size()));
  cuda::Bases bases{reinterpret_cast<uintptr_t>(a), reinterpret_cast<uintptr_t>(device_weights.data()),
                    reinterpret_cast<uintptr_t>(scratch.data())};
  ps = cuda::build_plan(m, bases, &plan);
  EXPECT_TRUE(ps.ok()) << ps.message();
  EXPECT_EQ(plan.scratch_bytes, need);  // the second binding plans the same scratch
  EXPECT_EQ(plan.weight_bytes, weight_bytes);  // and reads the same weights
  test::run_plan_on_host(plan);
  double worst = 0;
  for (int32_t idx : *m.graph().outputs()) {
    const fb::Tensor& t = *tensors->Get(idx);
    size_t n = 0;
    const float* ref = s->output_data(t.name()->str(), &n);
    const float* got = reinterpret_cast<const float*>(a + t.offset());
    double mx = 0, diff = 0;
    for (size_t i = 0; i < n; ++i) mx = std::max(mx, std::fabs(static_cast<double>(ref[i])));
    for (size_t i = 0; i < n; ++i) {
      const double d = std::fabs(static_cast<double>(ref[i]) - got[i]);
      diff = std::max(diff, std::isnan(d) ? INFINITY : d);
    }
    worst = std::max(worst, diff / (1 + mx));
  }
  if (plan_out) *plan_out = std::move(plan);
  return worst;
}

TEST(CudaPlan, HostRunOfThePlanMatchesTheCpuBackendRowMajor) {
  EXPECT_LE(plan_vs_cpu(cuda_all_ops(3).finish()), 1e-4);
}

TEST(CudaPlan, HostRunOfThePlanMatchesTheCpuBackendPacked) {
  GraphBuilder g = cuda_all_ops(4);
  g.pack_weights();  // ConvRowTile12 / GemmPanel16, as osmi-convert writes them
  cuda::Plan plan;
  EXPECT_LE(plan_vs_cpu(g.finish(), &plan), 1e-4);
  int packed_gemms = 0;
  for (const cuda::Step& s : plan.steps)
    if (const auto* gs = std::get_if<cuda::GemmStep>(&s.args); gs && gs->a_packing != cuda::kRowMajor) ++packed_gemms;
  EXPECT_GT(packed_gemms, 10);  // the kernels really read packed layouts in place
}

TEST(CudaPlan, HostRunOfThePlanMatchesTheCpuBackendNarrowWidth) {
  EXPECT_LE(plan_vs_cpu(cuda_all_ops(5, 24).finish()), 1e-4);
}

// A stored Winograd transform (osmi-convert --winograd-weights, for the CPU) is a Conv2d's
// weight 2, laid out after every other weight: the plan does not read it, so its bytes are not
// in the uploaded prefix, and the plan computes what it computes without it.
TEST(CudaPlan, StoredWinogradWeightsAreNotUploaded) {
  for (const bool packed : {false, true}) {
    GraphBuilder g = cuda_all_ops(6);
    if (packed) g.pack_weights();
    const int u = g.add_winograd_u("conv1");
    const std::vector<uint8_t> image = g.finish();
    LoadedImage li = load_image(image);
    ASSERT_TRUE(li.status.ok()) << li.status.message();
    cuda::Plan plan;
    ASSERT_TRUE(cuda::build_plan(*li.model, {}, &plan).ok());
    const fb::Tensor& ut = *li.model->graph().tensors()->Get(u);
    // U is last: the plan reads up to the weight before it, whose end is padded to U's 64 bytes.
    EXPECT_LE(plan.weight_bytes, ut.offset()) << "packed " << packed;
    EXPECT_EQ(format::align_up(plan.weight_bytes, 64), ut.offset()) << "packed " << packed;
    EXPECT_EQ(li.model->data_size(), ut.offset() + ut.size()) << "packed " << packed;
    EXPECT_LE(plan_vs_cpu(image), 1e-4) << "packed " << packed;
  }
}

TEST(CudaPlan, AttentionExpandsToProjectionsFusedCoreAndOutProjection) {
  GraphBuilder g(9);
  const int q = g.input("q", {5, 32});
  const int kv = g.input("kv", {7, 32});
  g.mark_output(g.mha("attn", q, kv, 4));
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  cuda::Plan plan;
  ASSERT_TRUE(cuda::build_plan(*li.model, {0x100000, 0x200000, 0x300000}, &plan).ok());
  ASSERT_EQ(plan.steps.size(), 5u);
  const auto& qp = std::get<cuda::GemmStep>(plan.steps[0].args);
  const auto& kp = std::get<cuda::GemmStep>(plan.steps[1].args);
  const auto& vp = std::get<cuda::GemmStep>(plan.steps[2].args);
  const auto& core = std::get<cuda::AttentionStep>(plan.steps[3].args);
  const auto& op = std::get<cuda::GemmStep>(plan.steps[4].args);
  EXPECT_EQ(qp.a_row0, 0);
  EXPECT_EQ(kp.a_row0, 32);
  EXPECT_EQ(vp.a_row0, 64);
  EXPECT_EQ(qp.n, 5);
  EXPECT_EQ(kp.n, 7);
  EXPECT_EQ(kp.bias, qp.bias + 32);
  EXPECT_EQ(core.q, qp.y);
  EXPECT_EQ(core.k, kp.y);
  EXPECT_EQ(core.v, vp.y);
  EXPECT_EQ(op.x, core.out);
  EXPECT_EQ(core.heads, 4);
  // Scratch pointers stay inside the planned scratch.
  for (const float* p : {qp.y, kp.y, vp.y, core.out}) {
    EXPECT_GE(reinterpret_cast<uintptr_t>(p), 0x300000u);
    EXPECT_LT(reinterpret_cast<uintptr_t>(p), 0x300000u + plan.scratch_bytes);
  }
  EXPECT_EQ(plan.inputs.size(), 2u);
  EXPECT_EQ(plan.outputs.size(), 1u);
}

TEST(CudaPlan, HeadDimAboveTheKernelLimitIsRejectedWithTheOpName) {
  GraphBuilder g(2);
  const int x = g.input("x", {3, 2 * (cuda::kMaxHeadDim + 16)});
  g.mark_output(g.mha("wide", x, x, 2));
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  cuda::Plan plan;
  const Status st = cuda::build_plan(*li.model, {}, &plan);
  EXPECT_EQ(st.code(), StatusCode::kUnimplemented);
  EXPECT_NE(st.message().find("op 'wide'"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("head dim 272"), std::string::npos) << st.message();
}

TEST(CudaLaunch, GridsCoverTheIterationSpace) {
  const cuda::LaunchDims g = cuda::gemm_launch(130, 65);
  EXPECT_EQ(g.gx, 2u);  // ceil(65 / 64) over N
  EXPECT_EQ(g.gy, 3u);  // ceil(130 / 64) over M
  EXPECT_EQ(g.block, static_cast<unsigned>(cuda::kGemmThreads));
  EXPECT_GE(static_cast<size_t>(g.gx) * cuda::kGemmBn, 65u);
  const cuda::LaunchDims a = cuda::attention_launch(4097, 8);
  EXPECT_EQ(a.gx, 1025u);
  EXPECT_EQ(a.gy, 8u);
  EXPECT_EQ(a.block, 128u);
  EXPECT_EQ(cuda::attention_smem_bytes(256), 4u * 256 * sizeof(float));
  EXPECT_EQ(cuda::elementwise_launch(0).gx, 1u);
  EXPECT_EQ(cuda::elementwise_launch(257).gx, 2u);
  EXPECT_TRUE(cuda::launch_fits(cuda::gemm_launch(64 * 65535, 1)));
  EXPECT_FALSE(cuda::launch_fits(cuda::gemm_launch(64 * 65535 + 1, 1)));
}

TEST(CudaGraph, StageMarksSplitRunsOfEqualStage) {
  cuda::Plan p;
  for (int stage : {0, 0, 1, 1, 1, 4, 0})
    p.steps.push_back(cuda::Step{cuda::FillStep{0, 0, nullptr}, stage, 0});
  const auto marks = cuda::stage_marks(p);
  ASSERT_EQ(marks.size(), 4u);
  EXPECT_EQ(marks[0].first_step, 0u);
  EXPECT_EQ(marks[1].first_step, 2u);
  EXPECT_EQ(marks[1].stage, 1);
  EXPECT_EQ(marks[2].first_step, 5u);
  EXPECT_EQ(marks[3].stage, 0);
  EXPECT_TRUE(cuda::stage_marks(cuda::Plan{}).empty());
}

TEST(CudaPinned, PageRangesAreAlignedMergedAndCoverEveryCopy) {
  const uintptr_t base = 0x10000 + 64;  // not page aligned
  const std::vector<cuda::IoCopy> copies = {{0, 100}, {4000, 200}, {20000, 8}, {0, 0}, {12288 - 64, 4096}};
  const auto r = cuda::pinned_page_ranges(base, copies, 4096);
  // [0x10000, 0x12000) from the first two, [0x13000, 0x15000) from the last, 0x14000.. merged.
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r[0].first, 0x10000u);
  EXPECT_EQ(r[0].second, 0x2000u);
  EXPECT_EQ(r[1].first, 0x13000u);
  EXPECT_EQ(r[1].second, 0x2000u);
  for (const auto& c : copies) {
    if (!c.bytes) continue;
    const bool covered = std::any_of(r.begin(), r.end(), [&](const auto& x) {
      return base + c.offset >= x.first && base + c.offset + c.bytes <= x.first + x.second;
    });
    EXPECT_TRUE(covered) << c.offset;
  }
  for (const auto& x : r) {
    EXPECT_EQ(x.first % 4096, 0u);
    EXPECT_EQ(x.second % 4096, 0u);
  }
}

// Device selection in a build without the CUDA backend (the CUDA build's own selection tests
// are cuda_selection_test.cpp).
TEST(CudaNotBuilt, AutoRunsOnTheCpuAndSaysWhyCudaFails) {
#ifdef OSMI_HAVE_CUDA
  GTEST_SKIP() << "the CUDA backend is built here; see the cuda.CudaSelection tests";
#else
  LoadedImage li = load_image(cuda_all_ops(1).finish());
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  SessionOptions o;
  std::unique_ptr<Session> s;
  ASSERT_TRUE(Session::create(*li.model, o, &s).ok());
  EXPECT_EQ(s->device(), Device::kCpu);
  EXPECT_EQ(s->device_note(), "CPU");
  o.device = Device::kAuto;
  ASSERT_TRUE(Session::create(*li.model, o, &s).ok());
  EXPECT_EQ(s->device(), Device::kCpu);
  EXPECT_EQ(s->device_note(), "auto: CUDA backend not built; running on the CPU");
  o.device = Device::kCuda;
  const Status st = Session::create(*li.model, o, &s);
  EXPECT_EQ(st.code(), StatusCode::kUnimplemented);
  EXPECT_EQ(st.message(), "CUDA backend not built");
#endif
}

}  // namespace
}  // namespace osmi::test
