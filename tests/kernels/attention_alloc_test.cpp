// mha_packed, the packed transformer layers, layernorm/groupnorm and the Sinkhorn entry points
// allocate nothing (all scratch is the caller's): its own binary because it replaces the global
// operator new. Allocations are counted on every thread, pool workers included.
#include <gtest/gtest.h>

#include "alloc_counter.h"

#include <atomic>
#include <cstdlib>
#include <new>
#include <vector>

#include "osmi/kernels/attention.h"
#include "osmi/kernels/gemm.h"
#include "osmi/kernels/norm.h"
#include "osmi/kernels/sinkhorn.h"
#include "osmi/kernels/thread_pool.h"
#include "osmi/kernels/transformer.h"

using osmi::test::g_allocations;
using osmi::test::g_counting;

namespace k = osmi::kernels;

TEST(AttentionAlloc, LayersNormsAndSinkhornAllocateNothing) {
  {  // the counter sees this binary's allocations (else the zero below would prove nothing)
    g_allocations = 0;
    g_counting = true;
    std::vector<int> probe(10);
    g_counting = false;
    ASSERT_EQ(g_allocations.load(), 1);
  }
  const int l = 20, lk = 30, e = 64, h = 4, ff = 96;
  auto packed = [](int n, int kk) {
    std::vector<float> w(size_t(n) * kk, 0.01f), p(k::packed_weight_floats(n, kk));
    k::pack_weight_nk(n, kk, w.data(), p.data());
    return p;
  };
  const auto in_w = packed(3 * e, e), out_w = packed(e, e), w1 = packed(ff, e), w2 = packed(e, ff);
  const std::vector<float> bias(3 * e + ff, 0.1f), ones(e, 1.0f), x(size_t(lk) * e, 0.5f);
  const k::MhaPackedWeights mw{in_w.data(), bias.data(), out_w.data(), bias.data()};
  const k::FfnPackedWeights fw{w1.data(), bias.data(), w2.data(), bias.data()};
  const k::LnWeights ln{ones.data(), bias.data()};
  std::vector<float> y(size_t(lk) * e);
  std::vector<double> a(10, 0.1), b(10, 0.1), c(100, 0.5), sk(k::sinkhorn_log_batch_scratch_doubles(10, 10) +
                                                              k::sinkhorn_log_scratch_doubles(10, 10));
  std::vector<k::SinkhornResult> res(3);
  std::vector<double> cb(300, 0.5), ab(30, 0.1), bb(30, 0.1);
  for (int threads : {1, 2}) {
    k::ThreadPool pool({threads, 50});
    std::vector<float> scratch(std::max({k::encoder_layer_packed_scratch_floats(l, e, h, ff, threads),
                                         k::decoder_layer_packed_scratch_floats(l, lk, e, h, ff, threads),
                                         k::mha_packed_scratch_floats({l, 1, e, h}, threads)}));
    g_allocations = 0;
    g_counting = true;
    for (int rep = 0; rep < 3; ++rep) {
      k::encoder_layer_packed(l, e, h, ff, 1e-5f, {mw, fw, ln, ln}, x.data(), x.data(), y.data(),
                              scratch.data(), &pool);
      k::decoder_layer_packed(l, lk, e, h, ff, 1e-5f, {mw, mw, fw, ln, ln, ln}, x.data(), x.data(),
                              x.data(), x.data(), y.data(), scratch.data(), &pool);
      k::mha_packed({l, 1, e, h}, mw, x.data(), nullptr, x.data(), nullptr, x.data(), y.data(),
                    scratch.data(), &pool);
      k::layernorm(lk, e, x.data(), x.data(), ones.data(), nullptr, 1e-5f, y.data(), &pool);
      k::groupnorm_tokens(lk, e, 4, x.data(), nullptr, nullptr, 1e-5f, y.data(), scratch.data());
      k::groupnorm_nchw(e, lk, 4, x.data(), nullptr, nullptr, 1e-5f, y.data());
      k::sinkhorn_log(10, 10, a.data(), b.data(), c.data(), 0.01, 50, 1e-9, sk.data());
      k::sinkhorn_log_batch(3, 10, 10, ab.data(), bb.data(), cb.data(), 0.01, 50, 1e-9, res.data(), sk.data());
    }
    g_counting = false;
    EXPECT_EQ(g_allocations.load(), 0) << "threads " << threads;
  }
}
