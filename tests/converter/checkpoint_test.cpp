// Checkpoint check (spec §6.3): every missing / unexpected / mis-shaped / wrongly typed tensor is
// named in one line; NaN values, truncated files and bad headers are clean errors.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>

#include "checkpoint.h"
#include "test_util.h"

namespace osmi::convert {
namespace {

using graph::ModelConfig;

class CheckpointTest : public ::testing::Test {
 protected:
  void SetUp() override {
    config_ = testing::load_named_config("tiny");
    tensors_ = testing::random_checkpoint(config_, 7, /*with_nbt=*/true);
    dir_ = testing::temp_dir("ckpt");
  }
  // Writes tensors_ (with config metadata unless told otherwise) and runs the checks.
  Status check(bool with_metadata = true, const std::string& config_path = "") {
    const std::string path = dir_ + "/c.safetensors";
    Status s = st::write_file(path, tensors_,
                              with_metadata ? testing::config_metadata(config_)
                                            : std::map<std::string, std::string>{});
    if (!s.ok()) return s;
    st::File f;
    if (!(s = st::File::open(path, &f)).ok()) return s;
    ModelConfig c;
    if (!(s = resolve_config(f, config_path, &c)).ok()) return s;
    return read_checkpoint(f, c, &weights_);
  }
  ModelConfig config_;
  std::map<std::string, st::TensorOut> tensors_;
  graph::WeightMap weights_;
  std::string dir_;
};

TEST_F(CheckpointTest, CompleteCheckpointPasses) {
  Status s = check();
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(weights_.size(), graph::expected_weights(config_).size());
  EXPECT_EQ(weights_.at("otvp.vertex_head.weight").size(), 2u * 32u);
}

TEST_F(CheckpointTest, NumBatchesTrackedIsOptional) {
  tensors_ = testing::random_checkpoint(config_, 7, /*with_nbt=*/false);
  Status s = check();
  EXPECT_TRUE(s.ok()) << s.message();
}

// §6.3: "rejects unknown keys, except *.num_batches_tracked": such a key off the ConvModule BN
// paths is ignored (whatever its dtype), while any other unknown key is still refused.
TEST_F(CheckpointTest, NumBatchesTrackedAnywhereIsIgnoredOtherUnknownKeysAreNot) {
  st::TensorOut nbt;
  nbt.dtype = st::DType::I64;
  nbt.bytes.assign(8, 0);
  tensors_["otvp.input_proj.gn.num_batches_tracked"] = nbt;
  tensors_["num_tracker.num_batches_tracked"] = st::make_f32({2}, {1.f, 2.f});
  Status s = check();
  EXPECT_TRUE(s.ok()) << s.message();
  tensors_["otvp.input_proj.gn.num_batches"] = nbt;
  s = check();
  EXPECT_EQ(s.message(), "checkpoint: unexpected otvp.input_proj.gn.num_batches");
}

TEST_F(CheckpointTest, ValuesAreCopiedExactly) {
  ASSERT_TRUE(check().ok());
  const st::TensorOut& src = tensors_.at("sbae.lang_proj.bias");
  std::vector<float> want(src.bytes.size() / 4);
  std::memcpy(want.data(), src.bytes.data(), src.bytes.size());
  EXPECT_EQ(weights_.at("sbae.lang_proj.bias"), want);
}

TEST_F(CheckpointTest, AllProblemsNamedInOneLine) {
  tensors_.erase("sbae.lang_proj.bias");
  tensors_.erase("otvp.decoder.norm.weight");
  tensors_["foo.bar"] = st::make_f32({2}, {1.f, 2.f});
  tensors_["sbae.lang_proj.weight"] = st::make_f32({64, 40}, std::vector<float>(64 * 40, 0.f));
  Status s = check();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(),
            "checkpoint: missing sbae.lang_proj.bias; missing otvp.decoder.norm.weight; "
            "unexpected foo.bar; sbae.lang_proj.weight has shape [64,40], expected [64,48]");
  EXPECT_EQ(s.message().find('\n'), std::string::npos);
}

TEST_F(CheckpointTest, HalfPrecisionIsConverted) {
  // 1.5 in F16 is 0x3E00, in BF16 0x3FC0.
  st::TensorOut h;
  h.dtype = st::DType::F16;
  h.shape = {2};
  h.bytes = {0x00, 0x3E, 0x00, 0x3E};
  tensors_["otvp.vertex_head.bias"] = h;
  st::TensorOut b = h;
  b.dtype = st::DType::BF16;
  b.shape = {32};
  b.bytes.clear();
  for (int i = 0; i < 32; ++i) b.bytes.insert(b.bytes.end(), {0xC0, 0x3F});
  tensors_["otvp.decoder.norm.bias"] = b;
  Status s = check();
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(weights_.at("otvp.vertex_head.bias"), (std::vector<float>{1.5f, 1.5f}));
  EXPECT_EQ(weights_.at("otvp.decoder.norm.bias"), std::vector<float>(32, 1.5f));
}

TEST_F(CheckpointTest, WrongDtypeIsNamed) {
  st::TensorOut t;
  t.dtype = st::DType::I32;
  t.shape = {2};
  t.bytes.assign(8, 0);
  tensors_["otvp.vertex_head.bias"] = t;
  Status s = check();
  EXPECT_EQ(s.message(), "checkpoint: otvp.vertex_head.bias has dtype I32, expected F32, F16 or BF16");
  tensors_ = testing::random_checkpoint(config_, 7, false);
  st::TensorOut nbt;
  nbt.dtype = st::DType::F32;
  nbt.bytes.assign(4, 0);
  tensors_["otvp.vertex_head.bias"] = st::make_f32({2}, {0.f, 0.f});
  tensors_["sbae.fusion_img.top_project.1.bn.num_batches_tracked"] = nbt;
  s = check();
  EXPECT_EQ(s.message(), "checkpoint: sbae.fusion_img.top_project.1.bn.num_batches_tracked has "
                         "dtype F32 shape [], expected an I64 scalar");
}

TEST_F(CheckpointTest, NonFiniteValuesAreNamed) {
  std::vector<float> v(64, 0.f);
  v[5] = std::nanf("");
  tensors_["sbae.lang_proj.bias"] = st::make_f32({64}, v);
  std::vector<float> w(2, 0.f);
  w[1] = INFINITY;
  tensors_["otvp.vertex_head.bias"] = st::make_f32({2}, w);
  Status s = check();
  EXPECT_EQ(s.message(),
            "checkpoint: sbae.lang_proj.bias has a non-finite value at index 5; "
            "otvp.vertex_head.bias has a non-finite value at index 1");
}

TEST_F(CheckpointTest, ConfigSources) {
  // Neither metadata nor --config.
  Status s = check(/*with_metadata=*/false);
  EXPECT_EQ(s.message(), "no model config: the checkpoint has no __metadata__[\"config\"] and no "
                         "--config was given");
  // --config alone works.
  s = check(false, testing::repo_path("models/configs/tiny.json"));
  EXPECT_TRUE(s.ok()) << s.message();
  // Both, equal: fine.
  s = check(true, testing::repo_path("models/configs/tiny.json"));
  EXPECT_TRUE(s.ok()) << s.message();
  // Both, different: refused, naming the first field that differs (not --config silently winning).
  s = check(true, testing::repo_path("models/configs/demo.json"));
  EXPECT_EQ(s.message(), "--config " + testing::repo_path("models/configs/demo.json") +
                             " disagrees with the checkpoint's __metadata__ config: H = 128 vs 64 (give one of "
                             "them, or make them equal)");
  // Both, differing only in an optional field the checkpoint declares (§3's pixel_scale = 1.0).
  graph::ModelConfig scaled = config_;
  scaled.pixel_scale = 1.0;
  const std::string path = dir_ + "/scaled.safetensors";
  ASSERT_TRUE(st::write_file(path, tensors_, {{"config", graph::config_to_json(scaled)}}).ok());
  st::File f;
  ASSERT_TRUE(st::File::open(path, &f).ok());
  ModelConfig c;
  s = resolve_config(f, testing::repo_path("models/configs/tiny.json"), &c);
  EXPECT_NE(s.message().find("disagrees with the checkpoint's __metadata__ config: pixel_scale = "), std::string::npos)
      << s.message();
  EXPECT_TRUE(resolve_config(f, "", &c).ok());
  EXPECT_EQ(c.pixel_scale, 1.0);
}

TEST_F(CheckpointTest, BadMetadataConfigIsNamed) {
  const std::string path = dir_ + "/m.safetensors";
  ASSERT_TRUE(st::write_file(path, tensors_, {{"config", "{\"H\": 64, \"bogus\": 1}"}}).ok());
  st::File f;
  ASSERT_TRUE(st::File::open(path, &f).ok());
  ModelConfig c;
  Status s = resolve_config(f, "", &c);
  EXPECT_EQ(s.message(), "checkpoint __metadata__ config: unknown field 'bogus'");
}

// Byte-level damage: the reader refuses before any tensor is exposed.
TEST_F(CheckpointTest, TruncatedAndBadHeaderFilesAreCleanErrors) {
  const std::string path = dir_ + "/t.safetensors";
  ASSERT_TRUE(st::write_file(path, tensors_, testing::config_metadata(config_)).ok());
  std::ifstream in(path, std::ios::binary);
  std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto open_bytes = [&](const std::vector<char>& b) {
    const std::string p = dir_ + "/damaged.safetensors";
    std::ofstream(p, std::ios::binary).write(b.data(), static_cast<std::streamsize>(b.size()));
    st::File f;
    return st::File::open(p, &f);
  };
  std::vector<char> truncated(bytes.begin(), bytes.end() - 100);
  Status s = open_bytes(truncated);
  EXPECT_FALSE(s.ok());
  EXPECT_EQ(s.message().find('\n'), std::string::npos);
  std::vector<char> huge_header = bytes;
  const uint64_t n = bytes.size() * 2;
  std::memcpy(huge_header.data(), &n, 8);
  s = open_bytes(huge_header);
  EXPECT_FALSE(s.ok());
  EXPECT_FALSE(open_bytes(std::vector<char>(5, 0)).ok());
}

// The header JSON is read strictly (graph/json_strict.h): a NUL byte (after which nlohmann would
// stop reading), a byte-order mark and a key given twice (a tensor listed twice: the last entry
// would win silently) are refused, naming the problem; space padding stays allowed (§6.3).
TEST_F(CheckpointTest, HeaderJsonIsReadStrictly) {
  auto file_with_header = [&](const std::string& header, const std::string& body) {
    std::vector<unsigned char> b(8);
    const uint64_t n = header.size();
    std::memcpy(b.data(), &n, 8);
    b.insert(b.end(), header.begin(), header.end());
    b.insert(b.end(), body.begin(), body.end());
    return b;
  };
  const std::string t = R"("t": {"dtype": "F32", "shape": [2], "data_offsets": [0, 8]})";
  const std::string body(8, '\0');
  struct Case {
    std::string header, want;
  };
  const std::vector<Case> cases = {
      {"{" + t + "}", ""},
      {"{" + t + "}    ", ""},
      {"{" + t + "}" + std::string(1, '\0') + "junk", "h: header has a NUL byte at offset "},
      {"\xEF\xBB\xBF{" + t + "}", "h: header starts with a UTF-8 byte-order mark"},
      {"{" + t + ", " + t + "}", "h: header has the key 't' twice in one object"},
      {R"({"__metadata__": {"config": "a", "config": "b"}, )" + t + "}", "h: header has the key 'config' twice in one object"},
      {"{" + t + ", ", "h: header is not valid JSON"},
  };
  for (const Case& c : cases) {
    const std::vector<unsigned char> b = file_with_header(c.header, body);
    st::File f;
    Status s = st::File::from_buffer(b.data(), b.size(), "h", &f);
    if (c.want.empty()) {
      EXPECT_TRUE(s.ok()) << c.header << ": " << s.message();
    } else {
      EXPECT_EQ(s.message().rfind(c.want, 0), 0u) << c.header << ": " << s.message();
    }
  }
}

}  // namespace
}  // namespace osmi::convert
