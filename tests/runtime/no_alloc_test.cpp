// Session::run performs no heap allocation. This binary replaces every global operator new /
// delete variant and the C allocation functions (malloc, calloc, realloc, aligned_alloc,
// posix_memalign, memalign) with counting wrappers, builds a model that uses every op type,
// runs it once to warm up, then asserts that 200 further runs allocate nothing.
// Not built with sanitizers (they own the allocator): the test skips itself there.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <random>

#include "graph_builder.h"
#include "osmi/session.h"

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define OSMI_COUNT_ALLOCATIONS 0
#else
#define OSMI_COUNT_ALLOCATIONS 1
#endif

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};
inline void note_allocation() {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

#if OSMI_COUNT_ALLOCATIONS
// ---- C allocator: forward to glibc's internal entry points ----
extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* __libc_memalign(size_t, size_t);
void __libc_free(void*);

void* malloc(size_t n) noexcept { note_allocation(); return __libc_malloc(n); }
void* calloc(size_t n, size_t s) noexcept { note_allocation(); return __libc_calloc(n, s); }
void* realloc(void* p, size_t n) noexcept { note_allocation(); return __libc_realloc(p, n); }
void free(void* p) noexcept { __libc_free(p); }
void* memalign(size_t a, size_t n) noexcept { note_allocation(); return __libc_memalign(a, n); }
void* aligned_alloc(size_t a, size_t n) noexcept { note_allocation(); return __libc_memalign(a, n); }
int posix_memalign(void** out, size_t a, size_t n) noexcept {
  note_allocation();
  void* p = __libc_memalign(a, n);
  if (!p) return ENOMEM;
  *out = p;
  return 0;
}
}

// ---- C++ operators: every replaceable variant ----
namespace {
void* counted_new(size_t n) {
  note_allocation();
  void* p = __libc_malloc(n ? n : 1);
  if (!p) throw std::bad_alloc();
  return p;
}
void* counted_new_aligned(size_t n, std::align_val_t a) {
  note_allocation();
  void* p = __libc_memalign(static_cast<size_t>(a), n ? n : 1);
  if (!p) throw std::bad_alloc();
  return p;
}
}  // namespace

void* operator new(size_t n) { return counted_new(n); }
void* operator new[](size_t n) { return counted_new(n); }
void* operator new(size_t n, const std::nothrow_t&) noexcept {
  try { return counted_new(n); } catch (...) { return nullptr; }
}
void* operator new[](size_t n, const std::nothrow_t&) noexcept {
  try { return counted_new(n); } catch (...) { return nullptr; }
}
void* operator new(size_t n, std::align_val_t a) { return counted_new_aligned(n, a); }
void* operator new[](size_t n, std::align_val_t a) { return counted_new_aligned(n, a); }
void* operator new(size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  try { return counted_new_aligned(n, a); } catch (...) { return nullptr; }
}
void* operator new[](size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  try { return counted_new_aligned(n, a); } catch (...) { return nullptr; }
}
void operator delete(void* p) noexcept { __libc_free(p); }
void operator delete[](void* p) noexcept { __libc_free(p); }
void operator delete(void* p, size_t) noexcept { __libc_free(p); }
void operator delete[](void* p, size_t) noexcept { __libc_free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { __libc_free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { __libc_free(p); }
void operator delete(void* p, std::align_val_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { __libc_free(p); }
void operator delete(void* p, size_t, std::align_val_t) noexcept { __libc_free(p); }
void operator delete[](void* p, size_t, std::align_val_t) noexcept { __libc_free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { __libc_free(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { __libc_free(p); }
#endif  // OSMI_COUNT_ALLOCATIONS

namespace osmi::test {
namespace {

long count_allocations(const std::function<void()>& body) {
  g_allocations = 0;
  g_counting = true;
  body();
  g_counting = false;
  return g_allocations.load();
}

// Every op type of the schema, so every kernel is covered by the guarantee.
std::vector<uint8_t> all_ops_model(bool packed) {
  GraphBuilder g(21);
  const int img = g.input("img", {3, 8, 8});
  const int c0 = g.conv2d("conv0", img, 16, 3, 2, fb::Activation::LeakyReLU);  // [16,4,4]
  g.ops.back().stage = fb::Stage::DarknetImg;
  // 3x3 stride 1, 16 input channels: the Winograd convolution (optimized mode's default).
  const int c1 = g.conv2d("conv1", c0, 8, 3, 1, fb::Activation::LeakyReLU);    // [8,4,4]
  g.ops.back().stage = fb::Stage::DarknetImg;
  // A second branch beside it: at >= 2 threads the two run side by side (concurrent branches).
  const int seg = g.input("seg", {3, 8, 8});
  const int c0s = g.conv2d("conv0_seg", seg, 16, 3, 2, fb::Activation::LeakyReLU);
  g.ops.back().stage = fb::Stage::DarknetSeg;
  const int c1s = g.conv2d("conv1_seg", c0s, 8, 3, 1, fb::Activation::LeakyReLU);
  g.ops.back().stage = fb::Stage::DarknetSeg;
  g.mark_output(c1s);
  const int pool = g.avgpool("pool", c1);                                    // [8,2,2]
  const int tok = g.to_tokens("tokens", pool);                               // [4,8]
  const int lang = g.input("lang", {1, 8});
  const int lin = g.linear("proj", tok, 16);                                  // [4,16]
  const int pe = g.posenc("pe", 2, 2, 8);                                     // [4,16]
  const int gn = g.groupnorm_tokens("gn", lin, 4);
  const int enc = g.encoder("enc", gn, 4, 32, pe);
  const int mem = g.linear("lang_proj", lang, 16);                            // [1,16]
  const int attn = g.mha("attn", enc, mem, 4);
  const int query = g.weight("query_embed", {3, 16});  // a Weight constant as an op input
  OpSpec fill("zeros", fb::OpOptions::FillOptions, [](flatbuffers::FlatBufferBuilder& f) {
    return fb::CreateFillOptions(f, 0.0f).Union();
  });
  const int tgt = g.activation("tgt", {3, 16});
  fill.outputs = {tgt};
  g.add_op(std::move(fill));
  const int dec = g.decoder("dec", tgt, attn, 4, 32, query, pe);
  const int ln = g.layernorm("ln", dec);
  const int head = g.linear("head", ln, 2);
  const int sig = g.sigmoid("sig", head);                                     // [3,2]
  const int cat = g.concat("cat", {sig, sig}, 0);                             // [6,2]
  const int mx = g.max_over_axis("mx", cat, 0);                               // [2]
  const int gt = g.input("gt", {4, 2});
  const int ot = g.sinkhorn("ot", sig, gt, 0.05);
  g.mark_output(mx);
  g.mark_output(ot);
  g.mark_output(cat);
  if (packed) g.pack_weights();
  return g.finish();
}

TEST(NoAllocation, CounterSeesAllocations) {
#if !OSMI_COUNT_ALLOCATIONS
  GTEST_SKIP() << "allocation counting is disabled under sanitizers";
#endif
  const long n = count_allocations([] {
    delete new int(1);
    std::free(std::malloc(8));
    std::vector<float> v(100);
    v.push_back(1.0f);
  });
  EXPECT_GE(n, 3);
}

// Reference kernels, the optimized kernels at 1/2/3 threads (pool workers count too: the
// replaced allocator is process-wide), on the row-major and the pre-packed file, and a run that
// misses its budget with deadline_is_error (the error Status must not allocate either).
TEST(NoAllocation, TwoHundredRunsAllocateNothing) {
#if !OSMI_COUNT_ALLOCATIONS
  GTEST_SKIP() << "allocation counting is disabled under sanitizers";
#endif
  struct Case { const char* what; bool packed_file; bool reference; int threads; bool miss; };
  const Case cases[] = {{"reference", false, true, 1, false},
                        {"optimized, 1 thread", false, false, 1, false},
                        {"optimized, 2 threads", false, false, 2, false},
                        {"optimized, packed file, 2 threads", true, false, 2, false},
                        {"optimized, packed file, 3 threads", true, false, 3, false},
                        {"optimized, 2 threads, missed deadline as error", true, false, 2, true}};
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    LoadedImage li = load_image(all_ops_model(c.packed_file));
    ASSERT_TRUE(li.status.ok()) << li.status.message();
    std::unique_ptr<Session> s;
    SessionOptions o;
    o.reference_kernels = c.reference;
    o.threads = c.threads;
    o.deadline_is_error = c.miss;
    o.budget_ms = c.miss ? 1e-9 : 0;
    ASSERT_TRUE(Session::create(*li.model, o, &s).ok());
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(-1, 1);
    // The row-major file carries no conv scratch (only pack_weights adds the kernels' need), so
    // its convs use session buffers, one per branch: the branches still run side by side.
    EXPECT_EQ(s->concurrent_branches(), !c.reference && c.threads == 2);
    // A packed file converts only the Winograd convs' weights: proof they run here.
    if (c.packed_file && !c.reference) {
      EXPECT_GT(s->converted_weight_bytes(), 0u);
    }
    for (const char* name : {"img", "seg", "lang", "gt"}) {
      size_t n = 0;
      float* p = s->input_data(name, &n);
      ASSERT_NE(p, nullptr) << name;
      for (size_t i = 0; i < n; ++i) p[i] = u(rng);
    }
    (void)s->run();  // warm-up
    RunStats stats;
    int failed = 0;
    const StatusCode want = c.miss ? StatusCode::kDeadlineExceeded : StatusCode::kOk;
    RunOptions ro;
    ro.budget_ms = c.miss ? 1e-9 : 0;
    const long n = count_allocations([&] {
      for (int i = 0; i < 100; ++i) failed += s->run().code() != want;
      for (int i = 0; i < 100; ++i) failed += s->run(ro, &stats).code() != want;
    });
    EXPECT_EQ(failed, 0);
    EXPECT_EQ(n, 0) << "Session::run allocated " << n << " times in 200 runs";
    EXPECT_GT(stats.total_ms, 0);
    EXPECT_EQ(stats.deadline_met, !c.miss);
  }
}

}  // namespace
}  // namespace osmi::test
