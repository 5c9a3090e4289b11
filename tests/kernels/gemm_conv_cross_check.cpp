// gemm_packed and conv2d_packed against the references on every ISA the CPU runs, without
// gtest, so the same check runs natively (ctest) and on a cross-compiled ARM build under qemu,
// where no target gtest exists:
//   srcs="dispatch thread_pool gemm_packed gemm_ukernel_scalar gemm_ukernel__neon conv2d_packed im2col_panels
//         conv2d_ref linear_ref"
//   aarch64-linux-gnu-g++ -std=c++20 -O2 -static -DOSMI_KERNELS_ARM=1 -Ikernels/include
//     -Ikernels/src tests/kernels/gemm_conv_cross_check.cpp $(for s in $srcs; do
//     echo kernels/src/$s.cpp; done) -lpthread -o /tmp/cross_check && qemu-aarch64 /tmp/cross_check
// (one command line; last run: scalar + neon, 36780 elements, 0 failures, qemu-aarch64 -cpu max)
// Tolerance as in gemm_packed_test.cpp: |Δ| <= 2·(K + 2)·u·(Σ|a·b| + |bias|) + 2u·(|ref| + |res|).
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "osmi/kernels/conv.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/gemm.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/thread_pool.h"
#include "../common/random_floats.h"

namespace k = osmi::kernels;

namespace {

int g_failures = 0, g_checks = 0;

const auto rnd = osmi::test::random_floats;

void expect_close(const char* what, double got, double ref, double abs_sum, double res, int kdim) {
  const double u = std::ldexp(1.0, -24);
  const double tol = 2.0 * (kdim + 2) * u * abs_sum + 2 * u * (std::fabs(ref) + std::fabs(res)) + 1e-30;
  ++g_checks;
  if (!(std::fabs(got - ref) <= tol) && g_failures++ < 10)
    std::printf("FAIL %s [%s]: got %.9g ref %.9g tol %.3g\n", what, k::isa_name(k::active_isa()), got, ref, tol);
}

void check_gemm(int m, int n, int kdim, k::ThreadPool* pool) {
  auto x = rnd(size_t(m) * kdim, 1), w = rnd(size_t(n) * kdim, 2), b = rnd(n, 3), r = rnd(size_t(m) * n, 4);
  std::vector<float> packed(k::packed_weight_floats(n, kdim)), y(size_t(m) * n), ref(size_t(m) * n);
  k::pack_weight_nk(n, kdim, w.data(), packed.data());
  k::GemmEpilogue ep;
  ep.bias = b.data();
  ep.residual = r.data();
  ep.ldr = n;
  ep.act = k::Act::LeakyReLU;
  k::gemm_packed(m, n, kdim, x.data(), kdim, packed.data(), y.data(), n, ep, pool);
  k::linear_ref(m, kdim, n, x.data(), w.data(), b.data(), r.data(), k::Act::LeakyReLU, 0.1f, ref.data());
  for (int i = 0; i < m; ++i)
    for (int o = 0; o < n; ++o) {
      double s = std::fabs(b[o]);
      for (int q = 0; q < kdim; ++q) s += std::fabs(double(x[i * kdim + q]) * w[o * kdim + q]);
      expect_close("gemm", y[i * n + o], ref[i * n + o], s, r[i * n + o], kdim);
    }
}

void check_conv(const k::Conv2dShape& s, k::ThreadPool* pool) {
  const int npix = s.out_h() * s.out_w(), kdim = s.cin * s.k * s.k;
  auto x = rnd(size_t(s.cin) * s.h * s.w, 5), w = rnd(size_t(s.cout) * kdim, 6), b = rnd(s.cout, 7);
  auto r = rnd(size_t(s.cout) * npix, 8);
  std::vector<float> packed(k::conv_weight_floats(s)), y(size_t(s.cout) * npix), ref(y.size());
  std::vector<float> scratch(k::conv2d_scratch_floats(s, pool ? pool->threads() : 1));
  k::pack_conv_weight(s, w.data(), packed.data());
  k::conv2d_packed(s, x.data(), packed.data(), b.data(), r.data(), k::Act::LeakyReLU, 0.1f, y.data(),
                   scratch.data(), pool);
  k::conv2d_ref(s, x.data(), w.data(), b.data(), r.data(), k::Act::LeakyReLU, 0.1f, ref.data());
  // Bound with Σ|w|·max|x| (x in [-1, 1]) per output channel: looser than per element, still
  // proportional to K·u and far below any layout or indexing error (O(1)).
  for (int o = 0; o < s.cout; ++o) {
    double s_abs = std::fabs(b[o]);
    for (int q = 0; q < kdim; ++q) s_abs += std::fabs(w[size_t(o) * kdim + q]);
    for (int p = 0; p < npix; ++p)
      expect_close("conv", y[size_t(o) * npix + p], ref[size_t(o) * npix + p], s_abs, r[size_t(o) * npix + p], kdim);
  }
}

}  // namespace

int main() {
  k::ThreadPool pool({2, 20});
  int isas = 0;
  for (k::Isa isa : {k::Isa::Scalar, k::Isa::Avx2, k::Isa::Avx512, k::Isa::Neon}) {
    if (!k::set_isa(isa)) continue;
    ++isas;
    for (k::ThreadPool* p : {static_cast<k::ThreadPool*>(nullptr), &pool}) {
      check_gemm(1, 37, 19, p);
      check_gemm(13, 33, 300, p);
      check_gemm(30, 70, 513, p);
      check_conv({3, 13, 17, 14, 3, 1}, p);
      check_conv({5, 11, 9, 7, 3, 2}, p);
      check_conv({33, 7, 19, 25, 1, 1}, p);
    }
    std::printf("%s: checked\n", k::isa_name(isa));
  }
  std::printf("%d ISAs, %d elements, %d failures\n", isas, g_checks, g_failures);
  return g_failures == 0 && isas >= 2 ? 0 : 1;
}
