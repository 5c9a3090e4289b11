// The converter's weight packing pass (converter/weight_packing.h): which tensors get which
// layout, packed bytes equal to the kernels' own pack functions, sizes as the runtime verifies.
#include <gtest/gtest.h>

#include <random>

#include "graph/osmi3d_graph.h"
#include "osmi/format.h"
#include "osmi/kernels/conv.h"
#include "osmi/kernels/gemm.h"
#include "test_util.h"
#include "weight_packing.h"
#include "../common/random_floats.h"

namespace osmi::convert {
namespace {

using graph::Graph;
using graph::TensorKind;

const auto random_values = osmi::test::random_floats;

TEST(WeightPacking, TinyGraphLayoutsAndSizes) {
  const graph::ModelConfig c = testing::load_named_config("tiny");
  Graph g;
  ASSERT_TRUE(graph::build_osmi3d_graph(c, nullptr, &g).ok());
  ASSERT_TRUE(pack_weights(&g).ok());
  std::vector<int> role(g.tensors.size(), 0);  // expected packing per tensor
  int convs = 0, gemms = 0;
  for (const graph::Op& op : g.ops) {
    if (std::holds_alternative<graph::Conv2dOpts>(op.options)) { role[op.weights[0]] = 2; ++convs; }
    if (std::holds_alternative<graph::LinearOpts>(op.options)) { role[op.weights[0]] = 1; ++gemms; }
    const bool dec = std::holds_alternative<graph::DecoderLayerOpts>(op.options);
    if (dec || std::holds_alternative<graph::EncoderLayerOpts>(op.options)) {
      for (int s : dec ? std::vector<int>{0, 2, 4, 6, 8, 10} : std::vector<int>{0, 2, 4, 6}) {
        role[op.weights[s]] = 1;
        ++gemms;
      }
    }
  }
  EXPECT_GE(convs, 40);  // two tiny DarkNets + fusion
  EXPECT_GT(gemms, 20);
  for (size_t t = 0; t < g.tensors.size(); ++t) {
    const graph::Tensor& w = g.tensors[t];
    EXPECT_EQ(w.packing, static_cast<uint32_t>(role[t])) << w.name;
    const uint64_t rows = static_cast<uint64_t>(w.shape[0]), per_row = w.numel() / w.shape[0];
    if (role[t] == 1) {
      EXPECT_EQ(w.stored_floats(), kernels::packed_weight_floats(int(rows), int(per_row))) << w.name;
    }
    if (role[t] == 2) {
      const kernels::Conv2dShape cs{int(w.shape[1]), 1, 1, int(rows), int(w.shape[2]), 1};
      EXPECT_EQ(w.stored_floats(), kernels::conv_weight_floats(cs)) << w.name;
    }
    if (role[t] == 0) {
      EXPECT_EQ(w.stored_floats(), static_cast<uint64_t>(w.numel())) << w.name;
    }
  }
}

// Hand-made graph with data: conv (cout 14, not a multiple of 12), linear (n 20, not a multiple
// of 16) and one shared bias; the packed bytes are the kernels' pack functions' output.
Graph small_graph() {
  Graph g;
  g.has_weight_data = true;
  auto add = [&](std::string n, TensorKind k, std::vector<int64_t> s, uint32_t seed) {
    graph::Tensor t{std::move(n), k, std::move(s), {}};
    if (k == TensorKind::Weight) t.data = random_values(static_cast<size_t>(t.numel()), seed);
    g.tensors.push_back(std::move(t));
    return static_cast<int>(g.tensors.size()) - 1;
  };
  const int x = add("x", TensorKind::Input, {5, 6, 6}, 0);
  const int cw = add("conv.weight", TensorKind::Weight, {14, 5, 3, 3}, 1);
  const int cb = add("conv.bias", TensorKind::Weight, {14}, 2);
  const int y = add("conv", TensorKind::Activation, {14, 6, 6}, 0);
  const int lw = add("lin.weight", TensorKind::Weight, {20, 14}, 3);
  const int lb = add("lin.bias", TensorKind::Weight, {20}, 4);
  const int z = add("lin", TensorKind::Output, {36, 20}, 0);
  g.ops.push_back({"conv", graph::Conv2dOpts{}, {x}, {y}, {cw, cb}, -1, graph::Stage::Other});
  g.ops.push_back({"lin", graph::LinearOpts{}, {y}, {z}, {lw, lb}, -1, graph::Stage::Other});
  g.inputs = {x};
  g.outputs = {z};
  return g;
}

TEST(WeightPacking, PackedDataEqualsTheKernelsPackFunctions) {
  Graph g = small_graph();
  const std::vector<float> conv_w = g.tensors[1].data, lin_w = g.tensors[4].data;
  const std::vector<float> bias = g.tensors[2].data;
  ASSERT_TRUE(pack_weights(&g).ok());
  const kernels::Conv2dShape cs{5, 6, 6, 14, 3, 1};
  std::vector<float> want(kernels::conv_weight_floats(cs));
  kernels::pack_conv_weight(cs, conv_w.data(), want.data());
  EXPECT_EQ(g.tensors[1].data, want);
  EXPECT_EQ(g.tensors[1].packing, format::kPackingConvRowTile12);
  EXPECT_EQ(g.tensors[1].bytes(), 24u * 45 * 4);
  want.assign(kernels::packed_weight_floats(20, 14), 0);
  kernels::pack_weight_nk(20, 14, lin_w.data(), want.data());
  EXPECT_EQ(g.tensors[4].data, want);
  EXPECT_EQ(g.tensors[4].packing, format::kPackingGemmPanel16);
  EXPECT_EQ(g.tensors[4].bytes(), 32u * 14 * 4);
  EXPECT_EQ(g.tensors[2].data, bias);  // biases stay row-major
  EXPECT_EQ(g.tensors[2].packing, format::kPackingRowMajor);
  // Idempotent: a second pass changes nothing.
  const Graph once = g;
  ASSERT_TRUE(pack_weights(&g).ok());
  EXPECT_EQ(g.tensors[1].data, once.tensors[1].data);
  EXPECT_EQ(g.tensors[4].data, once.tensors[4].data);
}

TEST(WeightPacking, OneWeightInTwoLayoutsIsAnError) {
  Graph g = small_graph();
  // The linear op reads the conv weight as its GEMM operand: two layouts for one tensor.
  g.ops[1].weights[0] = 1;
  const Status s = pack_weights(&g);
  EXPECT_EQ(s.code(), StatusCode::kInternal);
  EXPECT_EQ(s.message(), "packing: weight 'conv.weight' is used in two layouts (2 and 1)");
}

}  // namespace
}  // namespace osmi::convert
