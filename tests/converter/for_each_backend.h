// The converter tests' sweep of a Session over every kernel path: the reference kernels, then
// the optimized kernels on every ISA this CPU runs (isa_param.h) at each thread count.
#pragma once
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "../common/isa_param.h"
#include "osmi/session.h"

namespace osmi::testing {

// Calls f(options, label, out) for the reference kernels and for each (ISA, thread count) of the
// optimized kernels; f leaves its result in *out. For each ISA, the results at every thread
// count must equal the first one's bit for bit (the pool's chunking is fixed, spec'd reductions
// are not split across threads). The active ISA is restored afterwards.
template <class F>
void for_each_backend(F&& f, std::vector<int> thread_counts = {1, 2, 3}) {
  SessionOptions ref;
  ref.reference_kernels = true;
  std::vector<float> v;
  f(static_cast<const SessionOptions&>(ref), std::string("reference kernels"), &v);
  for (kernels::Isa isa : test::supported_isas()) {
    test::IsaGuard guard(isa);
    std::vector<float> first;
    for (int t : thread_counts) {
      SessionOptions so;
      so.threads = t;
      const std::string what = std::string(kernels::isa_name(isa)) + " " + std::to_string(t) + " thread(s)";
      f(static_cast<const SessionOptions&>(so), what, &v);
      if (first.empty()) first = v;
      else EXPECT_EQ(v, first) << what << " differs from " << thread_counts[0] << " thread(s)";
    }
  }
}

}  // namespace osmi::testing
