// Allocation-failure injection (issue 8 item 4): each public entry point that allocates
// (Model::load, Model::from_buffer, Session::create with an owned arena, a caller arena, a
// thread pool or reference kernels, Pipeline::create) is run once to count its allocations N,
// then N more times with the i-th allocation failing (i = 1..N). Every failing call must return a
// kResourceExhausted Status with a one-line message (no exception out of the API, no crash), must
// leave *out empty and must free everything it had allocated; the next call without a failure
// must succeed.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <functional>
#include <memory>
#include <new>
#include <string>
#include <vector>

#include "alloc_counter.h"
#include "osmi/model.h"
#include "osmi/pipeline.h"
#include "osmi/session.h"
#include "tiny_model.h"

namespace {

using osmi::Status;
using osmi::StatusCode;
using osmi::test::g_allocations;
using osmi::test::g_counting;
using osmi::test::g_fail_at;
using osmi::test::g_live_blocks;

// What one attempt observed, recorded without heap allocation so the leak count stays exact.
struct Attempt {
  bool threw = false;
  bool ok = false;
  bool out_set = false;
  StatusCode code = StatusCode::kOk;
  long allocations = 0;
  long live_delta = 0;
  char message[400] = {};
};

// `scenario` makes one attempt; it must destroy whatever it created before returning and report
// whether its output pointer was set.
using Scenario = std::function<Status(bool* out_set)>;

Attempt attempt(const Scenario& scenario, long fail_at) {
  Attempt a;
  const long live0 = g_live_blocks.load();
  {
    Status st;
    g_allocations = 0;
    g_fail_at = fail_at;
    g_counting = true;
    try {
      st = scenario(&a.out_set);
    } catch (...) {
      a.threw = true;
    }
    g_counting = false;
    g_fail_at = 0;
    a.allocations = g_allocations.load();
    a.code = st.code();
    a.ok = st.ok();
    std::snprintf(a.message, sizeof(a.message), "%s", st.message().c_str());
  }  // the Status (and its message) is freed before the live count is compared
  a.live_delta = g_live_blocks.load() - live0;
  return a;
}

void check_every_failure(const char* what, const Scenario& scenario) {
  const Attempt base = attempt(scenario, 0);
  ASSERT_FALSE(base.threw) << what;
  ASSERT_TRUE(base.ok) << what << ": the uninjected attempt must succeed";
  ASSERT_TRUE(base.out_set) << what;
  ASSERT_GT(base.allocations, 0) << what << ": nothing was allocated, nothing was tested";
  EXPECT_EQ(base.live_delta, 0) << what << ": the successful attempt leaked";
  const long n = base.allocations;
  for (long i = 1; i <= n; ++i) {
    const Attempt a = attempt(scenario, i);
    const std::string msg = a.message;
    ASSERT_FALSE(a.threw) << what << ": an exception escaped when allocation " << i << "/" << n << " failed";
    EXPECT_FALSE(a.ok) << what << ": allocation " << i << "/" << n << " failed and the call still succeeded";
    EXPECT_EQ(a.code, StatusCode::kResourceExhausted) << what << ", allocation " << i << "/" << n << ": " << msg;
    EXPECT_FALSE(a.out_set) << what << ", allocation " << i << ": *out set on failure";
    EXPECT_EQ(a.live_delta, 0) << what << ": " << a.live_delta << " block(s) leaked when allocation " << i
                               << "/" << n << " failed";
    EXPECT_FALSE(msg.empty()) << what << ", allocation " << i;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    const bool named = msg.rfind("out of memory", 0) == 0 || msg.rfind("cannot allocate the ", 0) == 0 ||
                       msg.rfind("cannot start the session's worker threads", 0) == 0;
    EXPECT_TRUE(named) << what << ", allocation " << i << ": unexpected message '" << msg << "'";
    if (::testing::Test::HasFailure()) return;  // one broken site is enough to read
  }
  const Attempt again = attempt(scenario, 0);
  EXPECT_TRUE(again.ok) << what << ": the attempt after the injected failures must succeed";
  EXPECT_EQ(again.allocations, n) << what << ": allocation count is not deterministic";
  std::printf("[ alloc    ] %s: %ld allocation sites, each failed once\n", what, n);
}

// The file's bytes in a 64-byte aligned buffer (from_buffer's contract).
struct AlignedImage {
  void* data = nullptr;
  size_t size = 0;
  explicit AlignedImage(const std::string& path) {
    FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) return;
    std::fseek(f, 0, SEEK_END);
    size = static_cast<size_t>(std::ftell(f));
    std::fseek(f, 0, SEEK_SET);
    data = std::aligned_alloc(64, (size + 63) / 64 * 64);
    if (data && std::fread(data, 1, size, f) != size) size = 0;
    std::fclose(f);
  }
  ~AlignedImage() { std::free(data); }
};

class AllocFailure : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    ASSERT_TRUE(osmi::Model::load(osmi::test::tiny_model_path(), {}, &model_).ok());
  }
  static void TearDownTestSuite() { model_.reset(); }
  static std::unique_ptr<osmi::Model> model_;
};
std::unique_ptr<osmi::Model> AllocFailure::model_;

// The checksum pass allocates nothing; skipping it keeps ~2500 loads quick under qemu (the
// aarch64/armhf stages) without changing which allocations are made.
osmi::LoadOptions no_checksum() {
  osmi::LoadOptions lo;
  lo.verify_checksum = false;
  return lo;
}

TEST_F(AllocFailure, ModelLoadFromFile) {
  const std::string path = osmi::test::tiny_model_path();
  check_every_failure("Model::load", [&](bool* set) {
    std::unique_ptr<osmi::Model> m;
    Status s = osmi::Model::load(path, no_checksum(), &m);
    *set = m != nullptr;
    return s;
  });
}

TEST_F(AllocFailure, ModelFromBuffer) {
  AlignedImage img(osmi::test::tiny_model_path());
  ASSERT_TRUE(img.data && img.size) << "cannot read the converted model";
  check_every_failure("Model::from_buffer", [&](bool* set) {
    std::unique_ptr<osmi::Model> m;
    Status s = osmi::Model::from_buffer(img.data, img.size, no_checksum(), &m);
    *set = m != nullptr;
    return s;
  });
}

Scenario session_scenario(const osmi::Model& model, osmi::SessionOptions o) {
  return [&model, o](bool* set) {
    std::unique_ptr<osmi::Session> s;
    Status st = osmi::Session::create(model, o, &s);
    *set = s != nullptr;
    return st;
  };
}

TEST_F(AllocFailure, SessionOwnedArena) {
  check_every_failure("Session::create (owned arena, 1 thread)", session_scenario(*model_, {}));
}

TEST_F(AllocFailure, SessionCallerArena) {
  const size_t n = model_->arena_bytes();
  void* arena = std::aligned_alloc(64, (n + 63) / 64 * 64);
  ASSERT_NE(arena, nullptr);
  osmi::SessionOptions o;
  o.arena = arena;
  o.arena_size = n;
  check_every_failure("Session::create (caller arena)", session_scenario(*model_, o));
  std::free(arena);
}

TEST_F(AllocFailure, SessionWithThreadPool) {
  osmi::SessionOptions o;
  // Three threads: two workers, so some failures hit while the first worker is already running
  // (kernels::ThreadPool must stop and join it before rethrowing, else std::terminate).
  o.threads = 3;
  check_every_failure("Session::create (3-thread pool)", session_scenario(*model_, o));
}

TEST_F(AllocFailure, SessionReferenceKernels) {
  osmi::SessionOptions o;
  o.reference_kernels = true;  // packed weights are unpacked into session memory at create
  check_every_failure("Session::create (reference kernels)", session_scenario(*model_, o));
}

TEST_F(AllocFailure, PipelineCreate) {
  osmi::PipelineOptions po;
  po.max_image_width = 640;
  po.max_image_height = 480;
  check_every_failure("Pipeline::create", [&](bool* set) {
    std::unique_ptr<osmi::Pipeline> p;
    Status st = osmi::Pipeline::create(*model_, po, &p);
    *set = p != nullptr;
    return st;
  });
}

}  // namespace
