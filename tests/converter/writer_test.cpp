// The .osmi writer on its own (no runtime): container header, FlatBuffers verifier, tensor table
// against the graph and the plan, weights bytes in the 64-aligned data section.
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <functional>
#include <fstream>
#include <random>

#include "convert.h"
#include "graph/osmi3d_graph.h"
#include "model_writer.h"
#include "osmi/container_writer.h"
#include "osmi/format.h"
#include "osmi/model.h"
#include "osmi/osmi_model_generated.h"
#include "test_util.h"

namespace osmi::convert {
namespace {

class WriterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    graph::ModelConfig c = testing::load_named_config("tiny");
    c.use_vci = false;  // an ablation, to see the config travel
    c.d_vci = 16;
    std::mt19937 rng(9);
    for (const graph::WeightSpec& s : graph::expected_weights(c)) wm_[s.name] = testing::random_values(s, rng);
    ASSERT_TRUE(graph::build_osmi3d_graph(c, &wm_, &g_).ok());
    ASSERT_TRUE(plan_graph(g_, &lt_, &plan_).ok());
    Status s = serialize_model(g_, lt_, plan_, &m_);
    ASSERT_TRUE(s.ok()) << s.message();
    image_ = build_container(m_.flatbuffer.data(), m_.flatbuffer.size(), m_.data.data(), m_.data.size());
  }
  graph::WeightMap wm_;
  graph::Graph g_;
  GraphLifetimes lt_;
  ArenaPlan plan_;
  SerializedModel m_;
  std::vector<uint8_t> image_;
};

TEST_F(WriterTest, FlatBufferVerifiesAndMatchesTheGraph) {
  flatbuffers::Verifier v(m_.flatbuffer.data(), m_.flatbuffer.size());
  ASSERT_TRUE(fb::VerifyModelBuffer(v));
  ASSERT_TRUE(fb::ModelBufferHasIdentifier(m_.flatbuffer.data()));
  const fb::Model* model = fb::GetModel(m_.flatbuffer.data());
  EXPECT_EQ(model->schema_version(), format::kSchemaVersion);
  EXPECT_EQ(model->producer()->str(), "osmi-convert 0.1.0");
  EXPECT_EQ(model->param_count(), g_.param_count);
  EXPECT_EQ(model->macs(), graph::graph_macs(g_));
  EXPECT_EQ(model->plan()->arena_bytes(), plan_.arena_bytes);
  EXPECT_EQ(model->plan()->lower_bound_bytes(), plan_.lower_bound_bytes);
  EXPECT_EQ(model->plan()->alignment(), 64u);
  const fb::ModelConfig* c = model->config();
  EXPECT_EQ(c->height(), 64);
  EXPECT_EQ(c->n_q(), 10);
  EXPECT_FALSE(c->use_vci());
  EXPECT_TRUE(c->use_ova());
  EXPECT_EQ(c->blocks()->size(), 5u);
  EXPECT_DOUBLE_EQ(c->pixel_scale(), 1.0 / 255.0);
  ASSERT_EQ(model->tensors()->size(), g_.tensors.size());
  ASSERT_EQ(model->ops()->size(), g_.ops.size());
  for (size_t i = 0; i < g_.ops.size(); ++i) {
    const fb::Op* op = model->ops()->Get(i);
    EXPECT_EQ(op->name()->str(), g_.ops[i].name);
    EXPECT_EQ(op->inputs()->size(), g_.ops[i].inputs.size());
    EXPECT_EQ(op->weights()->size(), g_.ops[i].weights.size());
    EXPECT_EQ(op->scratch(), g_.ops[i].scratch);
    EXPECT_EQ(static_cast<int>(op->stage()), static_cast<int>(g_.ops[i].stage));
  }
  const fb::Op* conv = model->ops()->Get(3);  // darknet.2 block 0 conv 1: residual
  ASSERT_EQ(conv->options_type(), fb::OpOptions::Conv2dOptions);
  EXPECT_TRUE(conv->options_as_Conv2dOptions()->has_residual());
  EXPECT_EQ(conv->options_as_Conv2dOptions()->kernel(), 3);
  std::vector<std::string> inputs;
  for (int i : *model->inputs()) inputs.push_back(model->tensors()->Get(i)->name()->str());
  EXPECT_EQ(inputs, (std::vector<std::string>{"img", "seg", "h_llp", "ova_feats"}));
}

TEST_F(WriterTest, TensorsAddressDataSectionAndArena) {
  const fb::Model* model = fb::GetModel(m_.flatbuffer.data());
  std::vector<uint64_t> plan_offset(g_.tensors.size(), UINT64_MAX);
  for (size_t i = 0; i < lt_.tensor_ids.size(); ++i) plan_offset[lt_.tensor_ids[i]] = plan_.offsets[i];
  for (size_t i = 0; i < g_.tensors.size(); ++i) {
    const fb::Tensor* t = model->tensors()->Get(i);
    const graph::Tensor& want = g_.tensors[i];
    EXPECT_EQ(t->name()->str(), want.name);
    EXPECT_EQ(t->dtype(), fb::DType::F32);
    EXPECT_EQ(t->size(), want.bytes());
    EXPECT_EQ(t->packing(), format::kPackingRowMajor);
    EXPECT_EQ(std::vector<int64_t>(t->shape()->begin(), t->shape()->end()), want.shape);
    if (want.kind == graph::TensorKind::Weight) {
      ASSERT_EQ(t->kind(), fb::TensorKind::Weight);
      EXPECT_EQ(t->offset() % format::kDataAlignment, 0u) << want.name;
      ASSERT_LE(t->offset() + t->size(), m_.data.size()) << want.name;
      EXPECT_EQ(std::memcmp(m_.data.data() + t->offset(), want.data.data(), t->size()), 0) << want.name;
    } else {
      EXPECT_EQ(t->offset(), plan_offset[i]) << want.name;
      EXPECT_LE(t->offset() + t->size(), plan_.arena_bytes) << want.name;
    }
  }
}

TEST_F(WriterTest, ContainerHeaderAndChecksum) {
  format::FileHeader h;
  ASSERT_GE(image_.size(), sizeof(h));
  std::memcpy(&h, image_.data(), sizeof(h));
  EXPECT_EQ(std::memcmp(h.magic, format::kMagic, 8), 0);
  EXPECT_EQ(h.flatbuffer_size, m_.flatbuffer.size());
  EXPECT_EQ(h.data_offset % format::kDataAlignment, 0u);
  EXPECT_EQ(h.data_size, m_.data.size());
  EXPECT_EQ(h.file_size, image_.size());
  EXPECT_EQ(h.checksum, format::container_checksum(image_.data(), image_.size()));
  EXPECT_EQ(std::memcmp(image_.data() + h.data_offset, m_.data.data(), m_.data.size()), 0);
}

// The runtime checks the config table against the graph (runtime/src/config_check.cpp): a file
// whose config disagrees with its tensors (valid checksum, e.g. hand-edited) fails Model load,
// instead of passing it and sizing the Pipeline's buffers from a wrong or negative height.
TEST_F(WriterTest, RuntimeRefusesAConfigThatDisagreesWithTheGraph) {
  auto load_with = [&](const std::function<void(graph::ModelConfig&)>& edit) {
    graph::Graph g = g_;
    edit(g.config);
    SerializedModel m;
    Status s = serialize_model(g, lt_, plan_, &m);
    if (!s.ok()) return s.message();
    const std::vector<uint8_t> img = build_container(m.flatbuffer.data(), m.flatbuffer.size(), m.data.data(), m.data.size());
    void* aligned = std::aligned_alloc(64, (img.size() + 63) / 64 * 64);
    std::memcpy(aligned, img.data(), img.size());
    std::unique_ptr<Model> model;
    s = Model::from_buffer(aligned, img.size(), {}, &model);
    model.reset();
    std::free(aligned);
    return s.ok() ? std::string("ok") : s.message();
  };
  const graph::ModelConfig& c = g_.config;
  EXPECT_EQ(load_with([](graph::ModelConfig&) {}), "ok");
  EXPECT_EQ(load_with([](graph::ModelConfig& x) { x.H += 32; }),
            "config: input 'img' has shape [3," + std::to_string(c.H) + "," + std::to_string(c.W) +
                "], the config says [3," + std::to_string(c.H + 32) + "," + std::to_string(c.W) + "]");
  EXPECT_EQ(load_with([](graph::ModelConfig& x) { x.H = -2147483584; }),
            "config: H = -2147483584, expected 1..65536");
  EXPECT_EQ(load_with([](graph::ModelConfig& x) { x.W = 48; }), "config: H x W = 64x48 must be multiples of 32");
  EXPECT_EQ(load_with([](graph::ModelConfig& x) { x.use_vci = true; }), "config: the graph has no input 'h_vci'");
  EXPECT_EQ(load_with([](graph::ModelConfig& x) { x.N_q = 12; }),
            "config: output 'vertices' has shape [" + std::to_string(c.N_q) + ",2], the config says [12,2]");
  EXPECT_EQ(load_with([](graph::ModelConfig& x) { x.pixel_scale = 0; }), "config: pixel_scale = 0.000000, expected finite > 0");
  EXPECT_EQ(load_with([](graph::ModelConfig& x) { x.use_seg = false; }),
            "config: input 'seg' is present but the config switches it off");
}

TEST_F(WriterTest, ShapesOnlyGraphIsNotWritable) {
  graph::Graph shapes_only;
  ASSERT_TRUE(graph::build_osmi3d_graph(testing::load_named_config("tiny"), nullptr, &shapes_only).ok());
  GraphLifetimes lt;
  ArenaPlan plan;
  ASSERT_TRUE(plan_graph(shapes_only, &lt, &plan).ok());
  SerializedModel m;
  EXPECT_EQ(serialize_model(shapes_only, lt, plan, &m).message(),
            "writer: the graph was built without weights (plan-only) and cannot be written");
}

}  // namespace
}  // namespace osmi::convert
