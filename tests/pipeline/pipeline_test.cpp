// The library pipeline (memory in, polygon + mask out) against the committed PyTorch golden of the
// tiny config: same vertices within spec §13's 1e-4, mask bit-identical to the reference kernel
// applied to the same vertices, resize kernel checks, and bad-input messages.
#include "osmi/pipeline.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <condition_variable>
#include <mutex>
#include <cmath>
#include <cstring>
#include <unistd.h>

#include "callers_embedder.h"
#include "convert.h"
#include "osmi/kernels/image_resize.h"
#include "osmi/kernels/reference.h"
#include "safetensors.h"

namespace {

struct Fixture {
  std::unique_ptr<osmi::Model> model;
  osmi::st::File golden;
  std::vector<uint8_t> img_u8, seg_u8;
  std::vector<float> llp, vci, ova, vertices;
  std::vector<uint8_t> mask;
};

Fixture& tiny() {
  static Fixture f = [] {
    Fixture x;
    const std::string dir = OSMI_TEST_DATA "/e2e_tiny/";
    // Per process: ctest runs each test case as its own process, possibly in parallel.
    const std::string out = ::testing::TempDir() + "/osmi_pipeline_tiny_" + std::to_string(getpid()) + ".osmi";
    osmi::convert::ConvertOptions co;
    co.weights = dir + "checkpoint.safetensors";
    co.output = out;
    osmi::convert::ConvertSummary sum;
    osmi::Status s = osmi::convert::convert(co, &sum);
    if (!s.ok()) throw std::runtime_error(s.message());
    s = osmi::Model::load(out, {}, &x.model);
    if (!s.ok()) throw std::runtime_error(s.message());
    s = osmi::st::File::open(dir + "golden.safetensors", &x.golden);
    if (!s.ok()) throw std::runtime_error(s.message());
    auto u8 = [&](const char* n) {
      const auto* t = x.golden.find(n);
      return std::vector<uint8_t>(t->data, t->data + t->nbytes);
    };
    x.img_u8 = u8("img_u8");
    x.seg_u8 = u8("seg_u8");
    x.mask = u8("mask");
    x.llp = osmi::st::to_f32(*x.golden.find("h_llp"));
    x.vci = osmi::st::to_f32(*x.golden.find("h_vci"));
    x.ova = osmi::st::to_f32(*x.golden.find("ova_feats"));
    x.vertices = osmi::st::to_f32(*x.golden.find("vertices"));
    return x;
  }();
  return f;
}

osmi::FrameInputs inputs(Fixture& f, osmi::ImageView* img, osmi::ImageView* seg) {
  const int H = osmi::model_inputs(*f.model).height, W = osmi::model_inputs(*f.model).width;
  *img = osmi::ImageView{f.img_u8.data(), W, H, 3, 0};
  *seg = osmi::ImageView{f.seg_u8.data(), W, H, 3, 0};
  osmi::FrameInputs in;
  in.image = *img;
  in.seg = seg;
  in.h_llp = f.llp.data();
  in.h_vci = f.vci.data();
  in.ova_feats = f.ova.data();
  return in;
}

}  // namespace

TEST(Pipeline, MatchesPyTorchGoldenAndMask) {
  Fixture& f = tiny();
  std::unique_ptr<osmi::Pipeline> p;
  ASSERT_TRUE(osmi::Pipeline::create(*f.model, {}, &p).ok());
  osmi::ImageView img, seg;
  osmi::FrameInputs in = inputs(f, &img, &seg);
  osmi::FrameResult r;
  osmi::Status s = p->run(in, &r);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_EQ(r.num_vertices * 2, int(f.vertices.size()));
  for (size_t i = 0; i < f.vertices.size(); ++i) EXPECT_NEAR(r.vertices_normalized[i], f.vertices[i], 1e-4) << i;
  size_t same = 0, uni = 0;
  for (size_t i = 0; i < f.mask.size(); ++i) {
    const bool a = r.mask[i] != 0, b = f.mask[i] != 0;
    same += a && b;
    uni += a || b;
  }
  EXPECT_GE(uni ? double(same) / uni : 1.0, 0.999);
  // The mask is exactly the §10 rasterisation of the reported pixel vertices.
  std::vector<uint8_t> want(size_t(r.width) * r.height);
  std::vector<double> scratch(r.num_vertices);
  osmi::kernels::rasterize_polygon_evenodd(r.num_vertices, r.vertices_px, r.height, r.width, want.data(), scratch.data());
  EXPECT_EQ(0, std::memcmp(want.data(), r.mask, want.size()));
}

TEST(Pipeline, ResizedFrameMapsVerticesBack) {
  Fixture& f = tiny();
  const int H = osmi::model_inputs(*f.model).height, W = osmi::model_inputs(*f.model).width;
  // A 2x nearest-neighbour upscale shrinks back to the original exactly under the box filter.
  std::vector<uint8_t> big(size_t(4) * H * W * 3);
  for (int r = 0; r < 2 * H; ++r)
    for (int c = 0; c < 2 * W; ++c)
      for (int k = 0; k < 3; ++k) big[(size_t(r) * 2 * W + c) * 3 + k] = f.img_u8[(size_t(r / 2) * W + c / 2) * 3 + k];
  osmi::PipelineOptions po;
  po.max_image_width = 2 * W;
  po.max_image_height = 2 * H;
  std::unique_ptr<osmi::Pipeline> p;
  ASSERT_TRUE(osmi::Pipeline::create(*f.model, po, &p).ok());
  osmi::ImageView img, seg;
  osmi::FrameInputs in = inputs(f, &img, &seg);
  in.image = osmi::ImageView{big.data(), 2 * W, 2 * H, 3, 0};
  osmi::FrameResult r;
  ASSERT_TRUE(p->run(in, &r).ok());
  for (size_t i = 0; i < f.vertices.size(); ++i) EXPECT_NEAR(r.vertices_normalized[i], f.vertices[i], 1e-4);
  for (int i = 0; i < r.num_vertices; ++i) {
    EXPECT_DOUBLE_EQ(r.vertices_px[2 * i], double(r.vertices_normalized[2 * i]) * 2 * W);
    EXPECT_DOUBLE_EQ(r.vertices_px[2 * i + 1], double(r.vertices_normalized[2 * i + 1]) * 2 * H);
  }
  EXPECT_EQ(r.width, 2 * W);
}

TEST(Pipeline, RejectsBadInputsWithNames) {
  Fixture& f = tiny();
  std::unique_ptr<osmi::Pipeline> p;
  ASSERT_TRUE(osmi::Pipeline::create(*f.model, {}, &p).ok());
  osmi::ImageView img, seg;
  osmi::FrameResult r;
  auto err = [&](auto mutate) {
    osmi::FrameInputs in = inputs(f, &img, &seg);
    std::vector<float> llp = f.llp;
    in.h_llp = llp.data();
    mutate(in, llp);
    osmi::Status s = p->run(in, &r);
    EXPECT_FALSE(s.ok());
    return s.message();
  };
  EXPECT_NE(err([](osmi::FrameInputs& in, auto&) { in.seg = nullptr; }).find("seg"), std::string::npos);
  EXPECT_NE(err([](osmi::FrameInputs& in, auto& llp) { llp[3] = NAN; in.h_llp = llp.data(); }).find("h_llp"), std::string::npos);
  EXPECT_NE(err([](osmi::FrameInputs& in, auto&) { in.ova_feats = nullptr; }).find("ova_feats"), std::string::npos);
  EXPECT_NE(err([](osmi::FrameInputs& in, auto&) { in.image.width = 1000; }).find("exceeds"), std::string::npos);
  EXPECT_NE(err([](osmi::FrameInputs& in, auto&) { in.image.channels = 1; }).find("channels"), std::string::npos);
  EXPECT_NE(err([](osmi::FrameInputs& in, auto&) { in.h_llp = nullptr; in.instruction = "bring the cup"; }).find("no text embedder"),
            std::string::npos);
}

using osmi::test::CallersEmbedder;

// An embedder that parks the run inside it until released, to make two runs overlap for certain.
class BlockingEmbedder final : public osmi::TextEmbedder {
 public:
  explicit BlockingEmbedder(int dim) : inner_(dim) {}
  const char* name() const override { return "blocking-test-embedder"; }
  int dim() const override { return inner_.dim(); }
  osmi::Status embed(std::string_view text, float* out) const override {
    std::unique_lock<std::mutex> lock(mu_);
    entered_ = true;
    cv_.notify_all();
    cv_.wait(lock, [&] { return released_; });
    return inner_.embed(text, out);
  }
  void wait_entered() {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return entered_; });
  }
  void release() {
    std::lock_guard<std::mutex> lock(mu_);
    released_ = true;
    cv_.notify_all();
  }

 private:
  CallersEmbedder inner_;
  mutable std::mutex mu_;
  mutable std::condition_variable cv_;
  mutable bool entered_ = false, released_ = false;
};

TEST(Pipeline, InstructionTextGoesThroughTheEmbedder) {
  Fixture& f = tiny();
  const int d = osmi::model_inputs(*f.model).d_llp;
  CallersEmbedder emb(d);
  osmi::PipelineOptions po;
  po.text_embedder = &emb;
  std::unique_ptr<osmi::Pipeline> p;
  ASSERT_TRUE(osmi::Pipeline::create(*f.model, po, &p).ok());
  osmi::ImageView img, seg;
  osmi::FrameInputs in = inputs(f, &img, &seg);
  in.h_llp = nullptr;
  in.instruction = "bring me the pillow closest to the potted plant";
  osmi::FrameResult a, b;
  ASSERT_TRUE(p->run(in, &a).ok());
  std::vector<float> va(a.vertices_normalized, a.vertices_normalized + 2 * a.num_vertices);
  std::vector<float> h(d);
  ASSERT_TRUE(emb.embed(in.instruction, h.data()).ok());
  in.instruction = {};
  in.h_llp = h.data();
  ASSERT_TRUE(p->run(in, &b).ok());
  for (int i = 0; i < 2 * a.num_vertices; ++i) EXPECT_EQ(va[i], b.vertices_normalized[i]);
}

// Misuse the helper audit found (each returned Ok or crashed before): the embedder against the
// model's encoder, an embedder's NaN, a vector and a text together, null pointers, negative
// maximum sizes, a short feature stride, both budgets, run() from two threads at once.
TEST(Pipeline, MisuseIsAStatusNotACrashOrASilentAnswer) {
  Fixture& f = tiny();
  ASSERT_TRUE(f.model->text_encoder().empty());
  const osmi::ModelInputs mi = osmi::model_inputs(*f.model);
  std::unique_ptr<osmi::Pipeline> p;
  osmi::PipelineOptions po;
  osmi::HashTextEmbedder builtin(mi.d_llp);  // osmi-hash-v1, which this model was not trained with
  po.text_embedder = &builtin;
  osmi::Status s = osmi::Pipeline::create(*f.model, po, &p);
  EXPECT_EQ(s.message(), "text_embedder 'osmi-hash-v1' does not match the model's text encoder (none: the model "
                         "takes h_llp/h_vci vectors)");
  po = {};
  EXPECT_FALSE(osmi::Pipeline::create(*f.model, po, nullptr).ok());
  po.max_image_width = -5;
  EXPECT_NE(osmi::Pipeline::create(*f.model, po, &p).message().find("negative"), std::string::npos);

  CallersEmbedder poisoned(mi.d_llp, NAN);
  po = {};
  po.text_embedder = &poisoned;
  ASSERT_TRUE(osmi::Pipeline::create(*f.model, po, &p).ok());
  osmi::ImageView img, seg;
  osmi::FrameInputs in = inputs(f, &img, &seg);
  osmi::FrameResult r;
  EXPECT_FALSE(p->run(in, nullptr).ok());
  in.instruction = "bring the cup";  // and in.h_llp is set too
  EXPECT_EQ(p->run(in, &r).message(), "h_llp: give the vector or the instruction, not both");
  in.h_llp = nullptr;
  EXPECT_NE(p->run(in, &r).message().find("produced a non-finite value at 1"), std::string::npos);

  po = {};
  po.session.budget_ms = 1e-6;  // the inference's budget alone; it always misses
  ASSERT_TRUE(osmi::Pipeline::create(*f.model, po, &p).ok());
  in = inputs(f, &img, &seg);
  ASSERT_TRUE(p->run(in, &r).ok());
  EXPECT_FALSE(r.inference.deadline_met);
  EXPECT_FALSE(r.deadline_met);  // was true: only the Pipeline's own budget counted
  po.session.deadline_is_error = true;
  ASSERT_TRUE(osmi::Pipeline::create(*f.model, po, &p).ok());
  s = p->run(in, &r);
  EXPECT_EQ(s.code(), osmi::StatusCode::kDeadlineExceeded);
  ASSERT_NE(r.vertices_px, nullptr);  // session.h: the outputs are still written
  EXPECT_EQ(r.num_vertices, mi.n_vertices);

  // Two threads on one Pipeline, overlapping for certain: the first run blocks inside its text
  // embedder until the second has been tried, and the second must be refused, not mixed in.
  BlockingEmbedder gate(mi.d_llp);
  po = {};
  po.text_embedder = &gate;
  ASSERT_TRUE(osmi::Pipeline::create(*f.model, po, &p).ok());
  in = inputs(f, &img, &seg);
  in.h_llp = nullptr;
  in.instruction = "bring the cup";
  osmi::Status first;
  std::thread t([&] {
    osmi::FrameResult mine;
    first = p->run(in, &mine);
  });
  gate.wait_entered();
  osmi::FrameInputs other = inputs(f, &img, &seg);
  s = p->run(other, &r);
  gate.release();
  t.join();
  EXPECT_EQ(s.message(), "Pipeline::run called while another run of this Pipeline is in progress (one Pipeline per thread)");
  EXPECT_TRUE(first.ok()) << first.message();
  EXPECT_TRUE(p->run(other, &r).ok());  // and the guard is released after a run
}

TEST(ImageResize, IdentityIsExactPreprocessing) {
  const int w = 5, h = 3;
  std::vector<uint8_t> rgba(size_t(w) * h * 4);
  for (size_t i = 0; i < rgba.size(); ++i) rgba[i] = uint8_t(i * 37);
  std::vector<float> out(3 * w * h), tmp(osmi::kernels::image_resize_scratch_floats(h, w));
  const float ps = 1.0f / 255.0f;
  osmi::kernels::image_to_planar(rgba.data(), w, h, 4, size_t(w) * 4, w, h, ps, out.data(), tmp.data());
  for (int c = 0; c < 3; ++c)
    for (int i = 0; i < w * h; ++i) EXPECT_EQ(out[c * w * h + i], float(rgba[size_t(i) * 4 + c]) * ps);
}

TEST(ImageResize, BoxAndBilinear) {
  // 4x2 -> 2x1 box: each output is the mean of a 2x2 block.
  const uint8_t src[] = {0, 0, 0, 10, 10, 10, 20, 20, 20, 30, 30, 30,
                         40, 40, 40, 50, 50, 50, 60, 60, 60, 70, 70, 70};
  std::vector<float> out(6), tmp(osmi::kernels::image_resize_scratch_floats(2, 2));
  osmi::kernels::image_to_planar(src, 4, 2, 3, 12, 2, 1, 1.0f, out.data(), tmp.data());
  EXPECT_FLOAT_EQ(out[0], 25.0f);  // (0+10+40+50)/4
  EXPECT_FLOAT_EQ(out[1], 45.0f);  // (20+30+60+70)/4
  // 2x1 -> 4x1 bilinear, half-pixel centres, clamped: 0, 2.5, 7.5, 10.
  const uint8_t two[] = {0, 0, 0, 10, 10, 10};
  std::vector<float> up(12), tmp2(osmi::kernels::image_resize_scratch_floats(1, 4));
  osmi::kernels::image_to_planar(two, 2, 1, 3, 6, 4, 1, 1.0f, up.data(), tmp2.data());
  EXPECT_FLOAT_EQ(up[0], 0.0f);
  EXPECT_FLOAT_EQ(up[1], 2.5f);
  EXPECT_FLOAT_EQ(up[2], 7.5f);
  EXPECT_FLOAT_EQ(up[3], 10.0f);
}
