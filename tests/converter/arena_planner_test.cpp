// Memory planner: hand-checked small cases, randomized lifetimes verified by the independent
// overlap checker, the checker itself catching corrupted plans, and the graph at demo/paper size.
#include <gtest/gtest.h>

#include <random>

#include "arena_planner.h"
#include "convert.h"
#include "graph/osmi3d_graph.h"
#include "test_util.h"

namespace osmi::convert {
namespace {

TEST(ArenaPlanner, DisjointLifetimesShareBytes) {
  // a [0,1], b [2,3]: same offset; c [1,2] overlaps both and goes above.
  const std::vector<Lifetime> buf = {{100, 0, 1}, {100, 2, 3}, {64, 1, 2}};
  ArenaPlan p = plan_arena(buf, 64);
  EXPECT_EQ(p.offsets[0], 0u);
  EXPECT_EQ(p.offsets[1], 0u);
  EXPECT_EQ(p.offsets[2], 128u);
  EXPECT_EQ(p.arena_bytes, 192u);
  EXPECT_EQ(p.lower_bound_bytes, 192u);
  EXPECT_TRUE(check_plan(buf, p).ok());
}

TEST(ArenaPlanner, FillsGapsAtTheLowestOffset) {
  // Largest first: A (256) at 0, B (128) overlaps A -> 256; C (64) overlaps only B -> 0.
  const std::vector<Lifetime> buf = {{256, 0, 1}, {128, 1, 2}, {64, 2, 2}};
  ArenaPlan p = plan_arena(buf, 64);
  EXPECT_EQ(p.offsets, (std::vector<uint64_t>{0, 256, 0}));
  EXPECT_EQ(p.arena_bytes, 384u);
  EXPECT_TRUE(check_plan(buf, p).ok());
}

TEST(ArenaPlanner, LowerBoundCountsAlignedLiveBytes) {
  const std::vector<Lifetime> buf = {{1, 0, 0}, {65, 0, 1}, {10, 1, 1}, {1000, 3, 3}};
  EXPECT_EQ(arena_lower_bound(buf, 64), 1024u);  // op 3: 1000 -> 1024
  EXPECT_EQ(arena_lower_bound({{1, 0, 0}, {65, 0, 1}, {10, 1, 1}}, 64), 64u + 128u);
  EXPECT_EQ(arena_lower_bound({}, 64), 0u);
}

TEST(ArenaPlanner, CheckerCatchesBadPlans) {
  const std::vector<Lifetime> buf = {{128, 0, 2}, {128, 1, 3}};
  ArenaPlan p = plan_arena(buf, 64);
  ASSERT_TRUE(check_plan(buf, p).ok());
  ArenaPlan overlap = p;
  overlap.offsets[1] = 64;  // aligned, but inside buffer 0 while both are live
  EXPECT_EQ(check_plan(buf, overlap).message(),
            "arena plan: buffers 0 and 1 are live together and overlap in bytes");
  ArenaPlan misaligned = p;
  misaligned.offsets[1] = 130;
  misaligned.arena_bytes = 400;
  EXPECT_FALSE(check_plan(buf, misaligned).ok());
  ArenaPlan small = p;
  small.arena_bytes = 200;
  EXPECT_FALSE(check_plan(buf, small).ok());
}

TEST(ArenaPlanner, RandomizedLifetimesAreOverlapFree) {
  std::mt19937 rng(12345);
  for (int trial = 0; trial < 300; ++trial) {
    const int n = 1 + static_cast<int>(rng() % 60), ops = 1 + static_cast<int>(rng() % 40);
    std::vector<Lifetime> buf(n);
    for (Lifetime& b : buf) {
      b.first = static_cast<int>(rng() % ops);
      b.last = b.first + static_cast<int>(rng() % (ops - b.first));
      b.bytes = (rng() % 4 == 0) ? rng() % 64 : rng() % 100000;  // some tiny and empty ones
    }
    const ArenaPlan p = plan_arena(buf, 64);
    Status s = check_plan(buf, p);
    ASSERT_TRUE(s.ok()) << "trial " << trial << ": " << s.message();
    EXPECT_GE(p.arena_bytes, p.lower_bound_bytes);
    uint64_t total = 0;
    for (const Lifetime& b : buf) total += (b.bytes + 63) / 64 * 64;
    EXPECT_LE(p.arena_bytes, total);  // never worse than no sharing at all
  }
}

// Branch tags (the two DarkNets, run side by side): a branch-1 and a branch-2 buffer never share
// a byte whatever their op indices; checked here directly, not through check_plan.
TEST(ArenaPlanner, BranchBuffersNeverShareBytes) {
  std::mt19937 rng(777);
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 1 + static_cast<int>(rng() % 50), ops = 1 + static_cast<int>(rng() % 30);
    std::vector<Lifetime> buf(n);
    for (Lifetime& b : buf) {
      b.first = static_cast<int>(rng() % ops);
      b.last = b.first + static_cast<int>(rng() % (ops - b.first));
      b.bytes = 1 + rng() % 50000;
      b.branch = static_cast<int>(rng() % 3);
    }
    const ArenaPlan p = plan_arena(buf, 64);
    ASSERT_TRUE(check_plan(buf, p).ok()) << "trial " << trial;
    EXPECT_GE(p.arena_bytes, p.lower_bound_bytes);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        if (buf[i].branch != 1 || buf[j].branch != 2) continue;
        const bool apart = p.offsets[i] + buf[i].bytes <= p.offsets[j] ||
                           p.offsets[j] + buf[j].bytes <= p.offsets[i];
        ASSERT_TRUE(apart) << "trial " << trial << ": buffers " << i << " and " << j;
      }
  }
  // check_plan itself refuses a cross-branch overlap that a sequential plan would allow.
  const std::vector<Lifetime> two = {{128, 0, 0, 1}, {128, 1, 1, 2}};
  ArenaPlan shared;
  shared.offsets = {0, 0};
  shared.arena_bytes = 128;
  EXPECT_FALSE(check_plan(two, shared).ok());
  std::vector<Lifetime> untagged = two;
  for (Lifetime& b : untagged) b.branch = 0;
  EXPECT_TRUE(check_plan(untagged, shared).ok());
}

// The real graphs: each DarkNet's tensors get its branch, and nothing else does; a sequential
// plan has no tags and a smaller (or equal) arena.
TEST(ArenaPlanner, DarknetsAreTaggedAsConcurrentBranches) {
  for (const char* name : {"tiny", "demo", "paper"}) {
    graph::Graph g;
    ASSERT_TRUE(graph::build_osmi3d_graph(testing::load_named_config(name), nullptr, &g).ok());
    const GraphLifetimes gl = graph_lifetimes(g, true);
    ASSERT_TRUE(gl.branches) << name;
    std::vector<int> branch_of(g.tensors.size(), -1);
    for (size_t i = 0; i < gl.tensor_ids.size(); ++i) branch_of[gl.tensor_ids[i]] = gl.lifetimes[i].branch;
    int tagged[3] = {0, 0, 0};
    for (const graph::Op& op : g.ops) {
      const int want = op.stage == graph::Stage::DarknetImg ? 1 : op.stage == graph::Stage::DarknetSeg ? 2 : 0;
      std::vector<int> ts = op.outputs;
      if (op.scratch >= 0) ts.push_back(op.scratch);
      for (int t : ts) {
        if (want) {
          EXPECT_EQ(branch_of[t], want) << name << " " << op.name;
        }
        ++tagged[branch_of[t] < 0 ? 0 : branch_of[t]];
      }
    }
    EXPECT_GT(tagged[1], 10) << name;
    EXPECT_EQ(tagged[1], tagged[2]) << name << ": the two DarkNets have the same ops";
    GraphLifetimes seq_l, conc_l;
    ArenaPlan seq, conc;
    ASSERT_TRUE(plan_graph(g, &seq_l, &seq, false).ok());
    ASSERT_TRUE(plan_graph(g, &conc_l, &conc, true).ok());
    EXPECT_FALSE(seq_l.branches);
    for (const Lifetime& l : seq_l.lifetimes) EXPECT_EQ(l.branch, 0);
    EXPECT_LE(seq.arena_bytes, conc.arena_bytes) << name;
    std::printf("[plan] %s: sequential arena %llu B, concurrent DarkNets %llu B\n", name,
                static_cast<unsigned long long>(seq.arena_bytes),
                static_cast<unsigned long long>(conc.arena_bytes));
  }
}

// Graph lifetimes: inputs from op 0, outputs to the end, scratch within its op.
TEST(ArenaPlanner, GraphLifetimeRules) {
  graph::Graph g;
  ASSERT_TRUE(graph::build_osmi3d_graph(testing::load_named_config("tiny"), nullptr, &g).ok());
  const GraphLifetimes gl = graph_lifetimes(g);
  const int last = static_cast<int>(g.ops.size()) - 1;
  for (size_t i = 0; i < gl.tensor_ids.size(); ++i) {
    const graph::Tensor& t = g.tensors[gl.tensor_ids[i]];
    const Lifetime& l = gl.lifetimes[i];
    EXPECT_NE(t.kind, graph::TensorKind::Weight);
    EXPECT_EQ(l.bytes, t.bytes());
    if (t.kind == graph::TensorKind::Input) {
      EXPECT_EQ(l.first, 0) << t.name;
    } else if (t.kind == graph::TensorKind::Output) {
      EXPECT_EQ(l.last, last) << t.name;
    } else if (t.kind == graph::TensorKind::Scratch) {
      EXPECT_EQ(l.first, l.last) << t.name;
    }
  }
  // ova_feats is read early but lives from op 0; the seg image too.
  for (size_t i = 0; i < gl.tensor_ids.size(); ++i) {
    if (g.tensors[gl.tensor_ids[i]].name == "seg") {
      EXPECT_GT(gl.lifetimes[i].last, 10);
    }
  }
}

// The real graphs: a valid plan within a few percent of the lower bound (values reported).
TEST(ArenaPlanner, DemoAndPaperGraphs) {
  for (const char* name : {"demo", "paper"}) {
    graph::Graph g;
    ASSERT_TRUE(graph::build_osmi3d_graph(testing::load_named_config(name), nullptr, &g).ok());
    GraphLifetimes gl;
    ArenaPlan p;
    Status s = plan_graph(g, &gl, &p);
    ASSERT_TRUE(s.ok()) << s.message();
    EXPECT_GE(p.arena_bytes, p.lower_bound_bytes);
    EXPECT_LE(static_cast<double>(p.arena_bytes), 1.10 * static_cast<double>(p.lower_bound_bytes));
    std::printf("[plan] %s: arena %llu B, lower bound %llu B (%.4fx)\n", name,
                static_cast<unsigned long long>(p.arena_bytes),
                static_cast<unsigned long long>(p.lower_bound_bytes),
                static_cast<double>(p.arena_bytes) / static_cast<double>(p.lower_bound_bytes));
  }
}

}  // namespace
}  // namespace osmi::convert
