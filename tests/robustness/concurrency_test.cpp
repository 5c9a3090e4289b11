// Two Sessions on ONE loaded Model, run from two threads at once (issue 8 item 5): the Model is
// shared read-only (weights used in place from the mapping), each Session has its own arena, so
// every output must be bit-identical to the same input run serially. Each thread cycles through
// its own input sets. Also run under ThreadSanitizer (scripts/test.sh tsan), which checks that
// the sharing is free of data races, not only of visible differences.
#include <gtest/gtest.h>

#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "osmi/model.h"
#include "osmi/osmi_model_generated.h"
#include "osmi/session.h"
#include "tiny_model.h"

namespace {

using Outputs = std::vector<std::vector<float>>;  // every model output, in graph order

struct InputSet {
  std::vector<std::vector<float>> values;  // every model input, in graph order
};

std::vector<std::string> names(const osmi::Model& m, bool inputs) {
  const osmi::fb::Model& g = m.graph();
  std::vector<std::string> out;
  for (int t : inputs ? *g.inputs() : *g.outputs()) out.push_back(g.tensors()->Get(t)->name()->str());
  return out;
}

InputSet make_inputs(osmi::Session& s, const std::vector<std::string>& in_names, unsigned seed) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f), sym(-1.0f, 1.0f);
  InputSet set;
  for (const auto& n : in_names) {
    size_t count = 0;
    EXPECT_NE(s.input_data(n, &count), nullptr) << n;
    std::vector<float> v(count);
    const bool image = n == "img" || n == "seg";
    for (auto& x : v) x = image ? unit(gen) : sym(gen);
    set.values.push_back(std::move(v));
  }
  return set;
}

// Runs one input set; false (with a gtest failure) if any call fails.
bool run_one(osmi::Session& s, const std::vector<std::string>& in_names,
             const std::vector<std::string>& out_names, const InputSet& in, Outputs* out) {
  for (size_t i = 0; i < in_names.size(); ++i) {
    const osmi::Status st = s.set_input(in_names[i], in.values[i].data(), in.values[i].size());
    if (!st.ok()) {
      ADD_FAILURE() << st.message();
      return false;
    }
  }
  const osmi::Status st = s.run();
  if (!st.ok()) {
    ADD_FAILURE() << st.message();
    return false;
  }
  out->resize(out_names.size());
  for (size_t i = 0; i < out_names.size(); ++i) {
    size_t n = 0;
    const float* y = s.output_data(out_names[i], &n);
    (*out)[i].assign(y, y + n);
  }
  return true;
}

bool bit_identical(const Outputs& a, const Outputs& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (a[i].size() != b[i].size() || std::memcmp(a[i].data(), b[i].data(), a[i].size() * sizeof(float)) != 0)
      return false;
  return true;
}

void two_sessions_match_serial(int session_threads, int iterations) {
  std::unique_ptr<osmi::Model> model;
  ASSERT_TRUE(osmi::Model::load(osmi::test::tiny_model_path(), {}, &model).ok());
  const auto in_names = names(*model, true), out_names = names(*model, false);
  ASSERT_FALSE(out_names.empty());
  osmi::SessionOptions o;
  o.threads = session_threads;

  // Serial reference: one session, every input set of both threads.
  constexpr int kSetsPerThread = 3;
  std::unique_ptr<osmi::Session> ref;
  ASSERT_TRUE(osmi::Session::create(*model, o, &ref).ok());
  std::vector<InputSet> sets[2];
  std::vector<Outputs> want[2];
  for (int t = 0; t < 2; ++t)
    for (int k = 0; k < kSetsPerThread; ++k) {
      sets[t].push_back(make_inputs(*ref, in_names, 1000u * t + k + 1));
      Outputs y;
      ASSERT_TRUE(run_one(*ref, in_names, out_names, sets[t].back(), &y));
      want[t].push_back(std::move(y));
    }
  ASSERT_FALSE(bit_identical(want[0][0], want[1][0])) << "different inputs must give different outputs";
  ref.reset();

  std::unique_ptr<osmi::Session> sessions[2];
  for (auto& s : sessions) ASSERT_TRUE(osmi::Session::create(*model, o, &s).ok());
  int mismatches[2] = {0, 0}, runs[2] = {0, 0};
  auto worker = [&](int t) {
    Outputs y;
    for (int i = 0; i < iterations; ++i) {
      const int k = (i + t) % kSetsPerThread;  // the threads are out of phase
      if (!run_one(*sessions[t], in_names, out_names, sets[t][k], &y)) return;
      ++runs[t];
      mismatches[t] += !bit_identical(y, want[t][k]);
    }
  };
  std::thread a(worker, 0), b(worker, 1);
  a.join();
  b.join();
  for (int t = 0; t < 2; ++t) {
    EXPECT_EQ(runs[t], iterations) << "thread " << t;
    EXPECT_EQ(mismatches[t], 0) << "thread " << t << ": runs that differ from the serial result";
  }
}

TEST(Concurrency, TwoSessionsOnOneModelMatchSerialRuns) { two_sessions_match_serial(1, 200); }

// Each session with its own 2-thread pool: four threads share the model.
TEST(Concurrency, TwoPooledSessionsOnOneModelMatchSerialRuns) { two_sessions_match_serial(2, 60); }

}  // namespace
