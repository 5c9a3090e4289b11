// Model loader: a valid image loads; every kind of damage is refused with a specific one-line
// message; with the checksum off, the structural checks alone still keep garbage from crashing.
#include <gtest/gtest.h>

#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>

#include "graph_builder.h"
#include "osmi/container_writer.h"
#include "osmi/format.h"
#include "osmi/kernels/conv_winograd.h"
#include "osmi/session.h"

namespace osmi::test {
namespace {

// img -> conv1 -> conv2(+res) -> pool -> tokens -> linear -> layernorm (output)
GraphBuilder chain_builder() {
  GraphBuilder g(3);
  const int img = g.input("img", {3, 8, 8});
  const int c1 = g.conv2d("conv1", img, 4, 3, 1, fb::Activation::LeakyReLU);
  const int c2 = g.conv2d("conv2", c1, 4, 3, 2, fb::Activation::ReLU);
  const int pool = g.avgpool("pool", c2);
  const int tok = g.to_tokens("tokens", pool);
  const int lin = g.linear("proj", tok, 6);
  const int enc = g.encoder("enc", lin, 2, 8);
  g.mark_output(g.layernorm("norm", enc));
  return g;
}

int tensor(const GraphBuilder& g, const std::string& name) {
  for (size_t i = 0; i < g.tensors.size(); ++i) {
    if (g.tensors[i].name == name) return static_cast<int>(i);
  }
  ADD_FAILURE() << "no tensor " << name;
  return -1;
}

// Loads `g` and expects kInvalidModel with exactly `message`.
void expect_rejected(GraphBuilder& g, const std::string& message) {
  LoadedImage li = load_image(g.finish());
  EXPECT_EQ(li.status.code(), StatusCode::kInvalidModel) << li.status.message();
  EXPECT_EQ(li.status.message(), message);
}

format::FileHeader header_of(const std::vector<uint8_t>& img) {
  format::FileHeader h;
  std::memcpy(&h, img.data(), sizeof(h));
  return h;
}
void set_header(std::vector<uint8_t>* img, const format::FileHeader& h) {
  std::memcpy(img->data(), &h, sizeof(h));
  reseal(img);
}

TEST(Loader, ValidModelLoadsAndIndexesNames) {
  GraphBuilder g = chain_builder();
  const auto image = g.finish();
  LoadedImage li = load_image(image);
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  EXPECT_EQ(li.model->file_size(), image.size());
  EXPECT_EQ(li.model->find_tensor("img"), 0);
  EXPECT_EQ(li.model->find_tensor("norm.out"), tensor(g, "norm.out"));
  EXPECT_EQ(li.model->find_tensor("missing"), -1);
  EXPECT_EQ(li.model->graph().ops()->size(), 7u);
  EXPECT_EQ(li.model->arena_bytes(), format::align_up(g.arena_bytes + 64, 64));
}

TEST(Loader, TruncatedAtAnyLengthIsRejected) {
  const auto image = chain_builder().finish();
  for (size_t len = 0; len < image.size(); len += (len < 256 ? 1 : 61)) {
    const std::vector<uint8_t> cut(image.begin(), image.begin() + len);
    LoadedImage li = load_image(cut);
    ASSERT_EQ(li.status.code(), StatusCode::kInvalidModel) << "length " << len;
    const std::string want =
        len < 64 ? "file is " + std::to_string(len) + " bytes, smaller than the 64-byte header"
                 : "file is truncated: header says " + std::to_string(image.size()) +
                       " bytes, file has " + std::to_string(len);
    ASSERT_EQ(li.status.message(), want);
  }
}

TEST(Loader, TrailingBytesAreRejected) {
  auto image = chain_builder().finish();
  image.push_back(0);
  EXPECT_EQ(load_image(image).status.message(),
            "file has 1 trailing bytes after the " + std::to_string(image.size() - 1) +
                " the header declares");
}

TEST(Loader, EverySampledSingleByteFlipIsRejected) {
  const auto image = chain_builder().finish();
  int checked = 0;
  for (size_t pos = 0; pos < image.size(); pos += (pos < 64 ? 1 : 7)) {
    auto bad = image;
    bad[pos] ^= 0x20;
    LoadedImage li = load_image(bad);
    ASSERT_FALSE(li.status.ok()) << "flip at " << pos << " was accepted";
    if (pos >= 64) {  // past the header only the checksum can tell
      ASSERT_EQ(li.status.message().rfind("checksum mismatch: header 0x", 0), 0u) << li.status.message();
    }
    ++checked;
  }
  EXPECT_GT(checked, 100);
}

TEST(Loader, HeaderFieldErrors) {
  const auto image = chain_builder().finish();
  auto bad = image;
  bad[0] = 'X';
  EXPECT_EQ(load_image(bad).status.message(), "bad magic: not an .osmi model file");

  format::FileHeader h = header_of(image);
  h.container_version = 2;
  bad = image;
  set_header(&bad, h);
  EXPECT_EQ(load_image(bad).status.message(),
            "container version 2 is not supported (this runtime reads version 1)");

  h = header_of(image);
  h.header_size = 128;
  bad = image;
  set_header(&bad, h);
  EXPECT_EQ(load_image(bad).status.message(), "header_size is 128, expected 64");

  h = header_of(image);
  h.flatbuffer_size = image.size();
  bad = image;
  set_header(&bad, h);
  EXPECT_NE(load_image(bad).status.message().find("flatbuffer range [64, +"), std::string::npos);

  h = header_of(image);
  h.data_offset += 8;
  h.data_size -= 8;
  bad = image;
  set_header(&bad, h);
  EXPECT_EQ(load_image(bad).status.message(),
            "data_offset " + std::to_string(h.data_offset) + " is not a multiple of 64");

  h = header_of(image);
  h.data_offset -= 64;
  h.data_size += 64;
  bad = image;
  set_header(&bad, h);
  EXPECT_NE(load_image(bad).status.message().find("overlaps the flatbuffer"), std::string::npos);

  h = header_of(image);
  h.data_size += 1;
  bad = image;
  set_header(&bad, h);
  EXPECT_NE(load_image(bad).status.message().find("does not end at file_size"), std::string::npos);

  bad = image;
  bad[64 + 4] = 'X';  // the FlatBuffer file identifier sits at bytes 4..7
  reseal(&bad);
  EXPECT_EQ(load_image(bad).status.message(), "flatbuffer lacks the \"OSMI\" file identifier");
}

TEST(Loader, ChecksumCanBeSkippedForVerifiedFiles) {
  auto image = chain_builder().finish();
  image[image.size() - 1] ^= 1;  // a weight byte: structurally fine, checksum wrong
  EXPECT_FALSE(load_image(image, true).status.ok());
  EXPECT_TRUE(load_image(image, false).status.ok());
}

TEST(Loader, NewerSchemaVersion) {
  GraphBuilder g = chain_builder();
  g.schema_version = format::kSchemaVersion + 1;
  expect_rejected(g, "model schema version " + std::to_string(format::kSchemaVersion + 1) +
                         " is newer than this runtime's " + std::to_string(format::kSchemaVersion));
}

TEST(Loader, WeightOffsetPastTheEnd) {
  GraphBuilder g = chain_builder();
  g.plan();
  const int w = tensor(g, "proj.weight");
  const uint64_t data_end = g.data_bytes;
  g.tensors[w].offset = format::align_up(data_end, 64);
  expect_rejected(g, "tensor 'proj.weight' [" + std::to_string(g.tensors[w].offset) +
                         ", +96) runs past the end of the " + std::to_string(data_end) +
                         "-byte data section");
}

TEST(Loader, WeightOffsetMisaligned) {
  GraphBuilder g = chain_builder();
  g.plan();
  g.tensors[tensor(g, "conv1.bias")].offset += 4;
  expect_rejected(g, "tensor 'conv1.bias' offset " +
                         std::to_string(g.tensors[tensor(g, "conv1.bias")].offset) +
                         " is not a multiple of 64");
}

TEST(Loader, ArenaOverlapBetweenLiveTensors) {
  GraphBuilder g = chain_builder();
  g.plan();
  // conv1.out is live during ops 0..1, conv2.out during 1..2: sharing bytes would corrupt conv2.
  g.tensors[tensor(g, "conv2.out")].offset = g.tensors[tensor(g, "conv1.out")].offset;
  const uint64_t off = g.tensors[tensor(g, "conv1.out")].offset;
  expect_rejected(g, "memory plan: tensors 'conv1.out' [" + std::to_string(off) + ", +1024) and "
                     "'conv2.out' [" + std::to_string(off) + ", +256) overlap in the arena while "
                     "both are live (ops 0..1 and 1..2)");
}

TEST(Loader, ArenaReuseAcrossDisjointLifetimesIsAccepted) {
  GraphBuilder g = chain_builder();
  g.plan();
  // img is dead after op 0; conv2.out is born at op 1: the same bytes may hold both.
  g.tensors[tensor(g, "conv2.out")].offset = g.tensors[tensor(g, "img")].offset;
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  // ...but an op's input and output may not share bytes (lifetimes are inclusive: no in-place).
  g.tensors[tensor(g, "norm.out")].offset = g.tensors[tensor(g, "enc.out")].offset;
  LoadedImage li2 = load_image(g.finish());
  EXPECT_NE(li2.status.message().find("overlap in the arena while both are live"), std::string::npos)
      << li2.status.message();
}

TEST(Loader, ArenaTensorPastTheArena) {
  GraphBuilder g = chain_builder();
  g.plan();
  g.arena_bytes -= 64;
  const auto& t = g.tensors.back();  // the last planned arena tensor
  expect_rejected(g, "tensor '" + t.name + "' [" + std::to_string(t.offset) + ", +" +
                         std::to_string(t.elements() * 4) + ") runs past the " +
                         std::to_string(g.arena_bytes) + "-byte arena");
}

TEST(Loader, OpUsingUndefinedTensor) {
  GraphBuilder g = chain_builder();
  std::swap(g.ops[1], g.ops[2]);  // pool now runs before conv2 writes its input
  expect_rejected(g, "op 1 'pool' (AvgPool2d) reads tensor 'conv2.out' before any op writes it");
}

TEST(Loader, TensorWrittenTwice) {
  GraphBuilder g = chain_builder();
  g.ops[1].outputs[0] = g.ops[0].outputs[0];
  g.ops[2].inputs[0] = g.ops[0].outputs[0];
  // conv2 writing conv1.out fails its shape check first; make shapes agree by re-pointing at
  // a tensor of the same shape instead: the model input.
  g = chain_builder();
  g.ops[0].outputs[0] = 0;  // conv1 writes img
  expect_rejected(g, "op 0 'conv1' (Conv2d): output 0 'img' has kind Input, expected Activation or Output");
}

TEST(Loader, MisShapedWeight) {
  GraphBuilder g = chain_builder();
  g.tensors[tensor(g, "conv2.weight")].shape = {4, 4, 1, 9};
  expect_rejected(g, "op 1 'conv2' (Conv2d): weight 0 'conv2.weight' has shape [4,4,1,9], expected [4,4,3,3]");
  g = chain_builder();
  g.tensors[tensor(g, "enc.linear1.weight")].shape = {8, 5};
  expect_rejected(g, "op 5 'enc' (TransformerEncoderLayer): weight 4 'enc.linear1.weight' has shape "
                     "[8,5], expected [8,6]");
}

TEST(Loader, StoredWinogradWeights) {
  GraphBuilder g = chain_builder();
  g.add_winograd_u("conv1");  // 3x3 stride 1: accepted, on either weight-0 layout
  LoadedImage li = load_image(g.finish());
  EXPECT_TRUE(li.status.ok()) << li.status.message();
  g = chain_builder();
  g.pack_weights();
  g.add_winograd_u("conv1");
  li = load_image(g.finish());
  EXPECT_TRUE(li.status.ok()) << li.status.message();

  g = chain_builder();
  g.add_winograd_u("conv2", 2);  // stride 2: its own transform, accepted on either layout too
  li = load_image(g.finish());
  EXPECT_TRUE(li.status.ok()) << li.status.message();
  g = chain_builder();
  g.pack_weights();
  g.add_winograd_u("conv2", 2);
  li = load_image(g.finish());
  EXPECT_TRUE(li.status.ok()) << li.status.message();

  {  // a 3x3 stride-3 conv has no Winograd form here
    GraphBuilder g3(3);
    const int img = g3.input("img", {3, 9, 9});
    g3.mark_output(g3.conv2d("conv3", img, 4, 3, 3, fb::Activation::LeakyReLU));
    g3.add_winograd_u("conv3");
    expect_rejected(g3, "op 0 'conv3' (Conv2d): has a Winograd weight (weight 2 'conv3.u') but is a 3x3 "
                        "stride-3 conv; Winograd F(2x2, 3x3) needs 3x3 stride 1 or 2");
  }
  g = chain_builder();
  g.add_winograd_u("conv2");  // the stride-1 transform on a stride-2 conv
  expect_rejected(g, "op 1 'conv2' (Conv2d): weight 2 'conv2.u' has packing 3 (WinogradF2x3); the third "
                     "weight of a stride-2 Conv2d must be WinogradF2x3S2");
  g = chain_builder();
  g.add_winograd_u("conv1", 2);  // and the other way round
  expect_rejected(g, "op 0 'conv1' (Conv2d): weight 2 'conv1.u' has packing 4 (WinogradF2x3S2); the third "
                     "weight of a stride-1 Conv2d must be WinogradF2x3 or WinogradF4x3");
  g = chain_builder();
  g.tensors[g.add_winograd_u("conv1")].packing = format::kPackingRowMajor;
  g.tensors[tensor(g, "conv1.u")].size_override = -1;
  expect_rejected(g, "op 0 'conv1' (Conv2d): weight 2 'conv1.u' has packing 0 (RowMajor); the third "
                     "weight of a stride-1 Conv2d must be WinogradF2x3 or WinogradF4x3");
  // F(4x4, 3x3): a stride-1 U only, 6x6, sampled like the others.
  const auto f4 = kernels::WinoTile::k4x4;
  g = chain_builder();
  g.add_winograd_u("conv1", 1, f4);
  li = load_image(g.finish());
  EXPECT_TRUE(li.status.ok()) << li.status.message();
  g = chain_builder();
  g.pack_weights();
  g.add_winograd_u("conv1", 1, f4);
  li = load_image(g.finish());
  EXPECT_TRUE(li.status.ok()) << li.status.message();
  {  // the F(4x4) U on the stride-2 conv
    GraphBuilder g2 = chain_builder();
    const int t = g2.add_winograd_u("conv1", 1, f4);
    g2.ops[1].weights.push_back(t);
    g2.ops[0].weights.pop_back();
    expect_rejected(g2, "op 1 'conv2' (Conv2d): weight 2 'conv1.u' has packing 5 (WinogradF4x3); the third "
                        "weight of a stride-2 Conv2d must be WinogradF2x3S2");
  }
  g = chain_builder();
  g.tensors[g.add_winograd_u("conv1", 1, f4)].shape = {4, 3, 4, 4};
  expect_rejected(g, "tensor 'conv1.u' has packing 5 (WinogradF4x3), which needs a shape of rank 4 "
                     "ending 6x6 and a packed size below 2^62 bytes; its shape is [4,3,4,4]");
  g = chain_builder();
  g.tensors[g.add_winograd_u("conv1", 1, f4)].values[35 * 36 + 2 * 12 + 3] -= 0.25f;  // last ξ (planes of 36), ci 2, co 3
  expect_rejected(g, "op 0 'conv1' (Conv2d): weight 2 'conv1.u' is not the Winograd transform of "
                     "weight 0 'conv1.weight' (output channel 3, input channel 2 differ): convert the "
                     "model again");
  g = chain_builder();
  g.tensors[g.add_winograd_u("conv2", 2)].shape = {4, 4, 4, 4};
  expect_rejected(g, "tensor 'conv2.u' has packing 4 (WinogradF2x3S2), which needs a shape of rank 4 "
                     "ending 5x5 and a packed size below 2^62 bytes; its shape is [4,4,4,4]");
  g = chain_builder();
  g.tensors[g.add_winograd_u("conv2", 2)].values[24 * 48 + 3 * 12 + 3] -= 0.25f;  // last ξ (planes of 48), ci 3, co 3
  expect_rejected(g, "op 1 'conv2' (Conv2d): weight 2 'conv2.u' is not the Winograd transform of "
                     "weight 0 'conv2.weight' (output channel 3, input channel 3 differ): convert the "
                     "model again");
  g = chain_builder();
  g.tensors[g.add_winograd_u("conv1")].shape = {4, 3, 3, 3};
  expect_rejected(g, "tensor 'conv1.u' has packing 3 (WinogradF2x3), which needs a shape of rank 4 "
                     "ending 4x4 and a packed size below 2^62 bytes; its shape is [4,3,3,3]");
  g = chain_builder();
  g.tensors[g.add_winograd_u("conv1")].shape = {4, 1, 4, 4};
  g.tensors[tensor(g, "conv1.u")].values.resize(16 * 12 * 1);
  g.tensors[tensor(g, "conv1.u")].size_override = 16 * 12 * 4;
  expect_rejected(g, "op 0 'conv1' (Conv2d): weight 2 'conv1.u' has shape [4,1,4,4], expected [4,3,4,4]");
  // Packing WinogradF2x3 anywhere but a Conv2d's third weight.
  g = chain_builder();
  g.add_winograd_u("conv1");
  std::swap(g.ops[0].weights[1], g.ops[0].weights[2]);  // U in the bias's slot
  expect_rejected(g, "op 0 'conv1' (Conv2d): weight 1 'conv1.u' has packing 3 (WinogradF2x3), but this "
                     "op reads it as RowMajor");
  g = chain_builder();
  g.add_winograd_u("conv1");
  std::swap(g.ops[0].weights[0], g.ops[0].weights[2]);  // U in the weight's slot
  expect_rejected(g, "op 0 'conv1' (Conv2d): weight 0 'conv1.u' has packing 3 (WinogradF2x3), but this "
                     "op reads it as ConvRowTile12 or RowMajor");
  // Data: a U that is another transform than this runtime's (loads with the checksum resealed).
  g = chain_builder();
  g.tensors[g.add_winograd_u("conv1")].values[0] += 0.5f;  // co 0, ci 0, ξ 0: a sampled pair
  expect_rejected(g, "op 0 'conv1' (Conv2d): weight 2 'conv1.u' is not the Winograd transform of "
                     "weight 0 'conv1.weight' (output channel 0, input channel 0 differ): convert the "
                     "model again");
}

TEST(Loader, MisShapedOutput) {
  GraphBuilder g = chain_builder();
  g.tensors[tensor(g, "pool.out")].shape = {4, 3, 2};
  expect_rejected(g, "op 2 'pool' (AvgPool2d): output 0 'pool.out' has shape [4,3,2], expected [4,2,2]");
}

TEST(Loader, ScratchTooSmallOrMissing) {
  GraphBuilder g = chain_builder();
  const int s = tensor(g, "enc.scratch");
  const int64_t floats = g.tensors[s].shape[0];
  g.tensors[s].shape = {floats - 1};
  expect_rejected(g, "op 5 'enc' (TransformerEncoderLayer): scratch 'enc.scratch' has " +
                         std::to_string(4 * (floats - 1)) + " bytes, the kernel needs " +
                         std::to_string(4 * floats) + " (a file from another osmi version: convert it again)");
  g = chain_builder();
  g.ops[5].scratch = -1;
  expect_rejected(g, "op 5 'enc' (TransformerEncoderLayer): needs a scratch tensor of " +
                         std::to_string(4 * floats) + " bytes, has none");
}

TEST(Loader, TensorTableErrors) {
  GraphBuilder g = chain_builder();
  g.tensors[tensor(g, "conv1.bias")].size_override = 12;
  expect_rejected(g, "tensor 'conv1.bias' has size 12 bytes, but its shape needs 16");

  g = chain_builder();
  g.tensors[tensor(g, "conv1.bias")].dtype = fb::DType::F16;
  expect_rejected(g, "tensor 'conv1.bias' has dtype F16; this runtime's kernels take F32 only");

  g = chain_builder();
  g.tensors[tensor(g, "conv1.bias")].dtype = static_cast<fb::DType>(9);
  expect_rejected(g, "tensor 'conv1.bias' has unknown dtype 9");

  g = chain_builder();
  g.tensors[tensor(g, "conv1.bias")].packing = 7;
  expect_rejected(g, "tensor 'conv1.bias' uses weight packing 7, which this runtime does not support");

  g = chain_builder();
  g.tensors[tensor(g, "conv1.bias")].shape = {4, 0};
  expect_rejected(g, "tensor 'conv1.bias' has non-positive dimension 0");

  g = chain_builder();
  g.tensors[tensor(g, "conv2.bias")].name = "conv1.bias";
  expect_rejected(g, "duplicate tensor name 'conv1.bias'");

  g = chain_builder();
  g.plan();
  g.tensors[tensor(g, "conv1.out")].offset += 32;
  expect_rejected(g, "tensor 'conv1.out' arena offset " +
                         std::to_string(g.tensors[tensor(g, "conv1.out")].offset) +
                         " is not a multiple of the plan alignment 64");
}

TEST(Loader, OpStructureErrors) {
  GraphBuilder g = chain_builder();
  g.ops[3].inputs[0] = 1000;
  expect_rejected(g, "op 3 'tokens' (ToTokens): input 0 index 1000 is out of range");

  g = chain_builder();
  g.ops[3].inputs.push_back(0);
  expect_rejected(g, "op 3 'tokens' (ToTokens): expects 1 inputs, 1 outputs and 0 weights, has 2, 1 and 0");

  g = chain_builder();
  g.ops[0].weights[0] = 0;
  expect_rejected(g, "op 0 'conv1' (Conv2d): weight 0 'img' has kind Input, expected Weight");

  g = chain_builder();
  g.ops[0].type = static_cast<fb::OpOptions>(99);
  expect_rejected(g, "op 0 'conv1' (unknown): unknown op type 99");

  g = chain_builder();
  g.ops[0].options = nullptr;
  expect_rejected(g, "op 0 'conv1' (Conv2d): has no options table");

  g = chain_builder();
  g.ops[2].options = [](flatbuffers::FlatBufferBuilder& f) {
    return fb::CreateAvgPool2dOptions(f, 3, 3).Union();
  };
  expect_rejected(g, "op 2 'pool' (AvgPool2d): only kernel 2 stride 2 pooling is supported, got kernel 3 stride 3");

  g = chain_builder();
  g.ops[5].options = [](flatbuffers::FlatBufferBuilder& f) {
    return fb::CreateTransformerEncoderLayerOptions(f, 6, 4, 8).Union();
  };
  expect_rejected(g, "op 5 'enc' (TransformerEncoderLayer): embed dim 6 is not divisible by 4 heads");
}

TEST(Loader, ModelInputOutputErrors) {
  GraphBuilder g = chain_builder();
  g.model_outputs.clear();
  expect_rejected(g, "tensor 'norm.out' has kind Output but is not in the model's outputs");

  g = chain_builder();
  g.model_inputs.push_back(g.model_inputs[0]);
  expect_rejected(g, "model inputs 'img' is listed twice");

  g = chain_builder();
  g.ops.pop_back();  // nothing writes norm.out any more
  expect_rejected(g, "model output 'norm.out' is never written by any op");
}

TEST(Loader, FileErrors) {
  std::unique_ptr<Model> m;
  Status s = Model::load("/nonexistent/model.osmi", {}, &m);
  EXPECT_EQ(s.code(), StatusCode::kIoError);
  EXPECT_EQ(s.message(), "cannot open '/nonexistent/model.osmi': No such file or directory");
  s = Model::load("/tmp", {}, &m);
  EXPECT_EQ(s.code(), StatusCode::kIoError);
  EXPECT_EQ(s.message(), "'/tmp' is not a regular file");
  alignas(64) static unsigned char buf[128] = {};
  s = Model::from_buffer(buf + 8, 64, {}, &m);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "model buffer is not 64-byte aligned");
}

// A FIFO is refused at once, not waited on for a writer (open without O_NONBLOCK blocked forever).
TEST(Loader, FifoIsRefusedWithoutBlocking) {
  const std::string fifo = testing::TempDir() + "/osmi_loader_fifo_" + std::to_string(::getpid());
  ::unlink(fifo.c_str());
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  std::unique_ptr<Model> m;
  const Status s = Model::load(fifo, {}, &m);
  ::unlink(fifo.c_str());
  EXPECT_EQ(s.message(), "'" + fifo + "' is not a regular file");
}

// Writing a model again to the path a loaded model maps (osmi-convert over a running robot's
// file) replaces the file by rename: the loaded model keeps its pages and still runs.
TEST(Loader, RewritingTheLoadedPathLeavesTheLoadedModelIntact) {
  GraphBuilder g = chain_builder();
  const std::vector<uint8_t> img = g.finish();
  const std::string path = testing::TempDir() + "/osmi_loader_rewrite_" + std::to_string(::getpid()) + ".osmi";
  format::FileHeader h;
  std::memcpy(&h, img.data(), sizeof(h));
  const uint8_t* fbuf = img.data() + format::kHeaderSize;
  ASSERT_TRUE(write_container(path, fbuf, h.flatbuffer_size, img.data() + h.data_offset, h.data_size).ok());
  std::unique_ptr<Model> m;
  ASSERT_TRUE(Model::load(path, {}, &m).ok());
  std::unique_ptr<Session> s;
  ASSERT_TRUE(Session::create(*m, {}, &s).ok());
  ASSERT_TRUE(s->run().ok());
  const uint8_t tiny_fb[8] = {};
  ASSERT_TRUE(write_container(path, tiny_fb, sizeof(tiny_fb), nullptr, 0).ok());  // a much shorter file
  EXPECT_TRUE(s->run().ok());  // truncating in place would have made this read fault (SIGBUS)
  s.reset();
  m.reset();
  std::remove(path.c_str());
}

// model.h: the Model must outlive its Sessions. Destroying it first stops the process with a
// message, instead of the use-after-free it would be.
TEST(LoaderDeathTest, DestroyingAModelBeforeItsSessionAbortsWithAMessage) {
  // "fast" (fork only): "threadsafe" re-executes the binary, which fails under qemu-user (cross
  // stages). The statement's Session has threads = 1, so no pool thread exists at the fork.
  GTEST_FLAG_SET(death_test_style, "fast");
  EXPECT_DEATH(
      {
        LoadedImage li = load_image(chain_builder().finish());
        std::unique_ptr<Session> s;
        if (!Session::create(*li.model, {}, &s).ok()) std::abort();
        li.model.reset();
      },
      "a Model was destroyed while 1 Session\\(s\\)/Pipeline\\(s\\) created from it are alive");
}

// A flipped arena_bytes can ask for gigabytes, which create() would legitimately allocate and
// zero; the test only runs models whose arena stays near the original's size.
void run_if_small(const Model& m) {
  if (m.arena_bytes() > (1u << 20)) return;
  std::unique_ptr<Session> s;
  if (Session::create(m, {}, &s).ok()) (void)s->run();
}

// With the checksum off, every single-byte flip of the FlatBuffer and random garbage behind a
// valid header must give either a clean error or a model that runs: never a crash (run this
// binary under the asan preset to make "never" mean something).
TEST(Loader, StructuralChecksSurviveGarbageWithoutChecksum) {
  const auto image = chain_builder().finish();
  const format::FileHeader h = header_of(image);
  int accepted = 0, rejected = 0;
  for (size_t pos = 64; pos < h.data_offset; ++pos) {
    for (uint8_t mask : {uint8_t{0x01}, uint8_t{0x80}, uint8_t{0xff}}) {
      auto bad = image;
      bad[pos] ^= mask;
      LoadedImage li = load_image(bad, false);
      if (!li.status.ok()) {
        ++rejected;
        EXPECT_EQ(li.status.message().find('\n'), std::string::npos);
        continue;
      }
      ++accepted;
      run_if_small(*li.model);
    }
  }
  EXPECT_GT(rejected, 0);
  std::mt19937 rng(42);
  for (int trial = 0; trial < 300; ++trial) {
    auto bad = image;
    const size_t n = 1 + rng() % 64;
    for (size_t i = 0; i < n; ++i) bad[64 + rng() % (h.data_offset - 64)] = static_cast<uint8_t>(rng());
    LoadedImage li = load_image(bad, false);
    if (li.status.ok()) run_if_small(*li.model);
  }
  for (int trial = 0; trial < 100; ++trial) {  // all-random FlatBuffer behind a valid header
    auto bad = image;
    for (size_t i = 64; i < h.data_offset; ++i) bad[i] = static_cast<uint8_t>(rng());
    EXPECT_FALSE(load_image(bad, false).status.ok());
  }
  RecordProperty("accepted_flips", accepted);
}

}  // namespace
}  // namespace osmi::test

namespace osmi::test {
namespace {

// Linear views x and y as row-major matrices: a [K] vector may produce a [1,N] row (the
// converter's h_mix), but the row count must still agree.
TEST(Loader, LinearVectorInputAndOneRowOutput) {
  GraphBuilder g(4);
  const int x = g.input("h", {8});
  const int y = g.linear("proj", x, 6);
  g.tensors[y].shape = {1, 6};
  g.mark_output(y);
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  g.tensors[y].shape = {2, 3};
  expect_rejected(g, "op 0 'proj' (Linear): output 0 'proj.out' has shape [2,3], expected 1 rows of 6");
}

}  // namespace
}  // namespace osmi::test
