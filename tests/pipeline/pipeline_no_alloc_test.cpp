// Pipeline::run performs no heap allocation in steady state (issue 2/5): global operator new and
// malloc are replaced and counted across 150 frames after the first.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <unistd.h>

#include "alloc_counter.h"
#include "callers_embedder.h"
#include "convert.h"
#include "osmi/pipeline.h"
#include "safetensors.h"

using osmi::test::g_allocations;

TEST(PipelineNoAlloc, SteadyStateAllocatesNothing) {
  osmi::test::g_counting = true;  // count from here on; only deltas are compared
  const std::string dir = OSMI_TEST_DATA "/e2e_tiny/";
  const std::string out = ::testing::TempDir() + "/osmi_pipeline_noalloc_" + std::to_string(getpid()) + ".osmi";
  osmi::convert::ConvertOptions co;
  co.weights = dir + "checkpoint.safetensors";
  co.output = out;
  osmi::convert::ConvertSummary sum;
  ASSERT_TRUE(osmi::convert::convert(co, &sum).ok());
  std::unique_ptr<osmi::Model> model;
  ASSERT_TRUE(osmi::Model::load(out, {}, &model).ok());
  osmi::st::File g;
  ASSERT_TRUE(osmi::st::File::open(dir + "golden.safetensors", &g).ok());
  const int H = osmi::model_inputs(*model).height, W = osmi::model_inputs(*model).width;
  std::vector<float> llp = osmi::st::to_f32(*g.find("h_llp")), vci = osmi::st::to_f32(*g.find("h_vci"));
  // A cloud instead of features, so the nearest-point path is covered too.
  const int d_os = osmi::model_inputs(*model).d_os;
  std::vector<float> xyz(3 * 500), feats(500 * d_os);
  for (size_t i = 0; i < xyz.size(); ++i) xyz[i] = float((i * 7919) % 1000) / 100.0f;
  for (size_t i = 0; i < feats.size(); ++i) feats[i] = float((i * 104729) % 200) / 100.0f - 1.0f;
  osmi::PointCloudView cloud{xyz.data(), 500, 3, feats.data(), 0};
  const auto* iu = g.find("img_u8");
  const auto* su = g.find("seg_u8");
  osmi::ImageView img{iu->data, W, H, 3, 0}, seg{su->data, W, H, 3, 0};
  osmi::test::CallersEmbedder emb(osmi::model_inputs(*model).d_vci);  // the model records no encoder
  osmi::PipelineOptions po;
  po.text_embedder = &emb;
  po.budget_ms = 1e6;
  std::unique_ptr<osmi::Pipeline> p;
  ASSERT_TRUE(osmi::Pipeline::create(*model, po, &p).ok());
  osmi::FrameInputs in;
  in.image = img;
  in.seg = &seg;
  in.h_llp = llp.data();
  in.description = "a living room with a sofa and a plant";
  in.cloud = &cloud;
  in.camera[0] = 1;
  osmi::FrameResult r;
  ASSERT_TRUE(p->run(in, &r).ok());
  const long before = g_allocations.load();
  void* probe = ::operator new(16);  // the counter really counts
  ::operator delete(probe);
  ASSERT_EQ(g_allocations.load(), before + 1);
  const long start = g_allocations.load();
  for (int i = 0; i < 150; ++i) ASSERT_TRUE(p->run(in, &r).ok());
  EXPECT_EQ(g_allocations.load() - start, 0) << "allocations in 150 steady-state frames";
  EXPECT_EQ(r.cloud_points, 500u);
}
