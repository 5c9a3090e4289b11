// Concurrent DarkNet branches (runtime/src/branch_plan.h): with >= 2 threads the DarknetImg and
// DarknetSeg op ranges run side by side, one thread each, only when the file's plan keeps their
// bytes apart. Checked here: the outputs equal the sequential run's bit for bit (each kernel's
// result does not depend on its thread count, so there is no tolerance), the DarkNet stage
// times are both reported, and every file the check must refuse runs sequentially and still
// gives the same outputs: branches sharing bytes (a valid sequential plan), a branch reading
// the other's tensor, branches with an op between them, one or three threads, the option off.
// In the tsan preset, so the side-by-side run is also race-checked.
#include <gtest/gtest.h>

#include <map>
#include <random>
#include <string>
#include <vector>

#include "graph_builder.h"
#include "osmi/session.h"

namespace osmi::test {
namespace {

enum class Variant { kApart, kSharedBytes, kDependency, kOpBetween };

// Two small "DarkNets" (3x3, 3x3 s2 with a residual, 1x1), their outputs concatenated by a
// Fusion-stage op and convolved once more.
GraphBuilder two_branches(Variant v) {
  GraphBuilder g(7);
  int out[2];
  const char* names[2] = {"img", "seg"};
  int first_act[2] = {-1, -1};
  for (int b = 0; b < 2; ++b) {
    const fb::Stage stage = b == 0 ? fb::Stage::DarknetImg : fb::Stage::DarknetSeg;
    const std::string p = names[b];
    const int x = g.input(p, {3, 20, 26});
    const int c1 = g.conv2d(p + ".c1", v == Variant::kDependency && b == 1 ? first_act[0] : x, 16, 3, 1,
                            fb::Activation::LeakyReLU);
    g.ops.back().stage = stage;
    first_act[b] = c1;
    const int r = g.conv2d(p + ".r", c1, 24, 1, 2, fb::Activation::LeakyReLU);  // residual source
    g.ops.back().stage = stage;
    const int c2 = g.conv2d(p + ".c2", c1, 24, 3, 2, fb::Activation::LeakyReLU, r);
    g.ops.back().stage = stage;
    out[b] = g.conv2d(p + ".c3", c2, 12, 1, 1, fb::Activation::LeakyReLU);
    g.ops.back().stage = stage;
    if (v == Variant::kOpBetween && b == 0) {
      const int between = g.sigmoid("between", out[0]);
      g.mark_output(between);
    }
  }
  const int cat = g.concat("fuse.cat", {out[0], out[1]}, 0);
  g.ops.back().stage = fb::Stage::Fusion;
  const int y = g.conv2d("fuse.conv", cat, 20, 3, 1, fb::Activation::LeakyReLU);
  g.ops.back().stage = fb::Stage::Fusion;
  g.mark_output(y);
  g.mark_output(out[1]);
  g.pack_weights();
  g.plan();
  if (v == Variant::kSharedBytes) {
    // The seg branch's first activation on top of the img branch's: a valid sequential plan
    // (their lifetimes are disjoint), but the branches would overwrite each other side by side.
    g.tensors[first_act[1]].offset = g.tensors[first_act[0]].offset;
  }
  return g;
}

using Outputs = std::map<std::string, std::vector<float>>;

struct Result {
  Outputs out;
  bool concurrent = false;
  RunStats stats;
};

Result run(const Model& m, const GraphBuilder& g, int threads, bool allow = true) {
  SessionOptions o;
  o.threads = threads;
  o.concurrent_branches = allow;
  std::unique_ptr<Session> s;
  const Status st = Session::create(m, o, &s);
  EXPECT_TRUE(st.ok()) << st.message();
  Result r;
  if (!s) return r;
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1, 1);
  for (int t : g.model_inputs) {
    std::vector<float> x(g.tensors[t].elements());
    for (float& e : x) e = u(rng);
    EXPECT_TRUE(s->set_input(g.tensors[t].name, x.data(), x.size()).ok());
  }
  for (int rep = 0; rep < 3; ++rep) EXPECT_TRUE(s->run(&r.stats).ok());  // reruns: no stale state
  for (int t : g.model_outputs) {
    size_t n = 0;
    const float* p = s->output_data(g.tensors[t].name, &n);
    r.out[g.tensors[t].name] = std::vector<float>(p, p + n);
  }
  r.concurrent = s->concurrent_branches();
  return r;
}

TEST(ConcurrentBranches, SideBySideEqualsSequentialBitForBit) {
  GraphBuilder g = two_branches(Variant::kApart);
  LoadedImage li = load_image(g.finish());
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  const Result one = run(*li.model, g, 1);
  EXPECT_FALSE(one.concurrent) << "one thread has no second thread to run a branch on";
  const Result off = run(*li.model, g, 2, false);
  EXPECT_FALSE(off.concurrent) << "SessionOptions::concurrent_branches = false";
  const Result three = run(*li.model, g, 3);
  EXPECT_FALSE(three.concurrent) << "3 threads: both DarkNets on all threads, one after the other";
  EXPECT_EQ(three.out, one.out);
  for (int threads : {2}) {
    const Result on = run(*li.model, g, threads);
    EXPECT_TRUE(on.concurrent) << threads << " threads";
    EXPECT_EQ(on.out, one.out) << threads << " threads";
    EXPECT_EQ(on.out, off.out) << threads << " threads";
    EXPECT_GT(on.stats.stage_ms[static_cast<int>(fb::Stage::DarknetImg)], 0.0);
    EXPECT_GT(on.stats.stage_ms[static_cast<int>(fb::Stage::DarknetSeg)], 0.0);
    EXPECT_GT(on.stats.stage_ms[static_cast<int>(fb::Stage::Fusion)], 0.0);
    EXPECT_GT(on.stats.total_ms, 0.0);
  }
}

TEST(ConcurrentBranches, PlansThatDoNotAllowItRunSequentially) {
  GraphBuilder apart = two_branches(Variant::kApart);
  LoadedImage ref = load_image(apart.finish());
  ASSERT_TRUE(ref.status.ok()) << ref.status.message();
  const Outputs want = run(*ref.model, apart, 1).out;
  for (Variant v : {Variant::kSharedBytes, Variant::kDependency, Variant::kOpBetween}) {
    GraphBuilder g = two_branches(v);
    LoadedImage li = load_image(g.finish());
    ASSERT_TRUE(li.status.ok()) << li.status.message();
    const Result one = run(*li.model, g, 1);
    const Result two = run(*li.model, g, 2);
    EXPECT_FALSE(two.concurrent) << "variant " << static_cast<int>(v);
    EXPECT_EQ(two.out, one.out) << "variant " << static_cast<int>(v);
    if (v == Variant::kSharedBytes) {
      EXPECT_EQ(two.out, want);  // same graph, other offsets
    }
  }
}

}  // namespace
}  // namespace osmi::test
