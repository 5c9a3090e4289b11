// Flash attention core and mha_packed against references, every ISA this CPU runs, 1 and 2
// threads (bit-identical: each output element has one owner and a fixed order).
//
// Tolerance, derived from the reduction lengths (eps = FLT_EPSILON):
//  * score s_ij: a float dot product of length dh: |ds| <= (dh + 1) eps A, A = max scale*sum|q k|;
//  * p = exp(s - m) then has relative error <= 2 (dh + 1) eps A + 2 eps (m is a computed score);
//  * o = sum p v / sum p: twice that relative error, plus the float sums over lk keys and one
//    rescale per key block: |do_d| <= max_j |v_jd| ((4 dh + 8) eps A + (3 lk + 12) eps).
// For the whole MHA the projections add reduction length e to q, k (dh -> dh + 2e in the score
// term) and an (e + 2) eps relative error to v and to out_proj. Chained through four reductions
// that worst case is loose enough (up to 18% of the output at e = 512) to hide real defects, so
// the MHA test uses the root-sum-square model of independent roundings instead: every length K
// above becomes R(K) = 4 sqrt(K) + 4 (a 4-sigma bound), and it asserts that the resulting
// tolerance stays below 2% of the output scale (a wrong head, bias or position term is
// O(10%); dropping one key is caught by the core test, whose bound is sharp enough for it).
#include <gtest/gtest.h>

#include "isa_param.h"

#include <cfloat>
#include <cmath>
#include <random>
#include <vector>

#include "osmi/kernels/attention.h"
#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/gemm.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/thread_pool.h"

namespace k = osmi::kernels;

namespace {

constexpr double kEps = FLT_EPSILON;

std::vector<float> randv(size_t n, uint32_t seed, float amp) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(-amp, amp);
  std::vector<float> v(n);
  for (auto& x : v) x = d(rng);
  return v;
}


// Double-precision attention core; also returns the per-head score magnitude A.
struct CoreRef {
  std::vector<double> o;   // [lq][e]
  std::vector<double> a;   // [heads]
  std::vector<double> vmax;  // [e]: max_j |v_j|
};
CoreRef core_ref(int lq, int lk, int e, int heads, const float* q, int ldq, const float* kk,
                 int ldk, const float* v, int ldv) {
  const int dh = e / heads;
  const double scale = 1.0 / std::sqrt(static_cast<double>(dh));
  CoreRef r{std::vector<double>(static_cast<size_t>(lq) * e), std::vector<double>(heads, 0.0),
            std::vector<double>(e, 0.0)};
  for (int j = 0; j < lk; ++j)
    for (int c = 0; c < e; ++c) r.vmax[c] = std::max(r.vmax[c], std::fabs(double(v[j * ldv + c])));
  std::vector<double> s(lk);
  for (int h = 0; h < heads; ++h)
    for (int i = 0; i < lq; ++i) {
      double mx = -INFINITY;
      for (int j = 0; j < lk; ++j) {
        double dot = 0, mag = 0;
        for (int d = 0; d < dh; ++d) {
          const double p = double(q[i * ldq + h * dh + d]) * kk[j * ldk + h * dh + d];
          dot += p;
          mag += std::fabs(p);
        }
        s[j] = dot * scale;
        r.a[h] = std::max(r.a[h], mag * scale);
        mx = std::max(mx, s[j]);
      }
      double den = 0;
      for (int j = 0; j < lk; ++j) den += (s[j] = std::exp(s[j] - mx));
      for (int d = 0; d < dh; ++d) {
        double acc = 0;
        for (int j = 0; j < lk; ++j) acc += s[j] * v[j * ldv + h * dh + d];
        r.o[static_cast<size_t>(i) * e + h * dh + d] = acc / den;
      }
    }
  return r;
}

class AttentionSimd : public osmi::test::IsaParamTest {};

}  // namespace

TEST_P(AttentionSimd, CoreMatchesDoubleReference) {
  k::ThreadPool pool(k::ThreadPoolOptions{2});
  // Model shapes (OTVP encoder 300x300 d_h 32, decoder cross 10x300, decoder self 10x10,
  // SBAE-like d_h 256 with fewer rows), odd sizes for row/key tails, and d_h 12 (not a whole
  // vector: the dispatcher falls back to the scalar core).
  const int shapes[][4] = {{300, 300, 256, 8}, {10, 300, 256, 8}, {10, 10, 256, 8},
                           {53, 70, 512, 2},   {5, 3, 48, 4},     {49, 1, 64, 2},
                           {7, 129, 128, 4}};
  for (const auto& sh : shapes) {
    const int lq = sh[0], lk = sh[1], e = sh[2], heads = sh[3];
    SCOPED_TRACE(testing::Message() << lq << "x" << lk << " e " << e << " h " << heads);
    // q and k interleaved in one [l][2e] buffer (as the fused projection writes them), v apart.
    const int ldq = 2 * e, ldk = 2 * e, ldv = e;
    const auto qk = randv(static_cast<size_t>(std::max(lq, lk)) * 2 * e, lq + lk, 1.5f);
    const auto v = randv(static_cast<size_t>(lk) * e, e, 1.0f);
    const CoreRef r = core_ref(lq, lk, e, heads, qk.data(), ldq, qk.data() + e, ldk, v.data(), ldv);
    std::vector<float> scratch(k::attention_heads_scratch_floats(lk, e));
    std::vector<float> o1(static_cast<size_t>(lq) * e), o2(o1.size());
    k::attention_heads(lq, lk, e, heads, qk.data(), ldq, qk.data() + e, ldk, v.data(), ldv,
                       o1.data(), e, scratch.data(), nullptr);
    k::attention_heads(lq, lk, e, heads, qk.data(), ldq, qk.data() + e, ldk, v.data(), ldv,
                       o2.data(), e, scratch.data(), &pool);
    EXPECT_EQ(o1, o2);
    const int dh = e / heads;
    // Sensitivity: the answer with the last key dropped must differ from the reference by more
    // than the tolerance somewhere, or an off-by-one in the key-block tails could pass.
    const CoreRef drop = lk > 1 ? core_ref(lq, lk - 1, e, heads, qk.data(), ldq, qk.data() + e,
                                           ldk, v.data(), ldv)
                                : r;
    double worst = 0, drop_excess = 0;
    for (int i = 0; i < lq; ++i)
      for (int c = 0; c < e; ++c) {
        const size_t at = static_cast<size_t>(i) * e + c;
        const double tol = r.vmax[c] * ((4.0 * dh + 8) * kEps * r.a[c / dh] + (3.0 * lk + 12) * kEps);
        const double err = std::fabs(o1[at] - r.o[at]);
        ASSERT_LE(err, tol) << "row " << i << " col " << c;
        worst = std::max(worst, err / tol);
        drop_excess = std::max(drop_excess, std::fabs(drop.o[at] - r.o[at]) / tol);
      }
    if (lk > 1) {
      EXPECT_GT(drop_excess, 1.0);
    }
    std::printf("  %dx%d e%d h%d: worst error / tolerance %.3f\n", lq, lk, e, heads, worst);
  }
}

namespace {

struct MhaCase {
  int lq, lk, e, heads;
  bool self, qpos, kpos, residual;
};

double rss(double k_len) { return 4.0 * std::sqrt(k_len) + 4.0; }

void run_mha_case(const MhaCase& c, k::ThreadPool* pool) {
  const int e = c.e;
  const size_t ee = static_cast<size_t>(e) * e;
  // Weight scale 1/sqrt(e) keeps activations O(1), like a trained layer.
  const float ws = 1.0f / std::sqrt(static_cast<float>(e));
  const auto in_w = randv(3 * ee, 1, 2.0f * ws), out_w = randv(ee, 2, ws);
  const auto in_b = randv(3 * e, 3, 0.1f), out_b = randv(e, 4, 0.1f);
  const auto xq = randv(static_cast<size_t>(c.lq) * e, 5, 1.0f);
  const auto xkv = c.self ? xq : randv(static_cast<size_t>(c.lk) * e, 6, 1.0f);
  const auto qpos = randv(static_cast<size_t>(c.lq) * e, 7, 1.0f);
  const auto kpos = c.self ? qpos : randv(static_cast<size_t>(c.lk) * e, 8, 1.0f);
  const auto res = randv(static_cast<size_t>(c.lq) * e, 9, 1.0f);
  const float* qp = c.qpos ? qpos.data() : nullptr;
  const float* kp = c.kpos ? kpos.data() : nullptr;

  std::vector<float> want(static_cast<size_t>(c.lq) * e);
  std::vector<float> rs(k::mha_scratch_floats({c.lq, c.lk, e, c.heads}));
  k::mha_ref({c.lq, c.lk, e, c.heads}, {in_w.data(), in_b.data(), out_w.data(), out_b.data()},
             xq.data(), qp, xkv.data(), kp, want.data(), rs.data());
  if (c.residual)
    for (size_t i = 0; i < want.size(); ++i) want[i] += res[i];

  std::vector<float> pin(k::packed_weight_floats(3 * e, e)), pout(k::packed_weight_floats(e, e));
  k::pack_weight_nk(3 * e, e, in_w.data(), pin.data());
  k::pack_weight_nk(e, e, out_w.data(), pout.data());
  std::vector<float> got(want.size());
  std::vector<float> scratch(k::mha_packed_scratch_floats({c.lq, c.lk, e, c.heads}, pool ? pool->threads() : 1));
  k::mha_packed({c.lq, c.lk, e, c.heads}, {pin.data(), in_b.data(), pout.data(), out_b.data()},
                xq.data(), qp, c.self ? xq.data() : xkv.data(), c.self ? qp : kp,
                c.residual ? res.data() : nullptr, got.data(), scratch.data(), pool);

  // Tolerance inputs in double: |Q|,|K| products (A), |V| and |out_proj| magnitudes.
  const int dh = e / c.heads;
  auto proj_abs = [&](const std::vector<float>& x, const float* pos, int rows, int block,
                      std::vector<double>* val, std::vector<double>* mag) {
    val->assign(static_cast<size_t>(rows) * e, 0.0);
    mag->assign(static_cast<size_t>(rows) * e, 0.0);
    for (int i = 0; i < rows; ++i)
      for (int o = 0; o < e; ++o) {
        double acc = in_b[block * e + o], m = std::fabs(in_b[block * e + o]);
        for (int j = 0; j < e; ++j) {
          const double xv = pos ? double(x[i * e + j] + pos[i * e + j]) : double(x[i * e + j]);
          acc += xv * in_w[(block * e + o) * static_cast<size_t>(e) + j];
          m += std::fabs(xv * in_w[(block * e + o) * static_cast<size_t>(e) + j]);
        }
        (*val)[static_cast<size_t>(i) * e + o] = acc;
        (*mag)[static_cast<size_t>(i) * e + o] = m;
      }
  };
  std::vector<double> q, qm, kk, km, v, vm;
  proj_abs(xq, qp, c.lq, 0, &q, &qm);
  proj_abs(xkv, kp, c.lk, 1, &kk, &km);
  proj_abs(xkv, nullptr, c.lk, 2, &v, &vm);
  const double scale = 1.0 / std::sqrt(double(dh));
  double a = 0;  // max over heads/rows/keys of scale * sum |q k|
  for (int h = 0; h < c.heads; ++h)
    for (int i = 0; i < c.lq; ++i)
      for (int j = 0; j < c.lk; ++j) {
        double m = 0;
        for (int d = 0; d < dh; ++d) m += std::fabs(q[i * e + h * dh + d] * kk[j * e + h * dh + d]);
        a = std::max(a, m * scale);
      }
  std::vector<double> t(e, 0.0);  // per attention-output column: error bound of o
  for (int n = 0; n < e; ++n) {
    double vmax = 0, vmag = 0;
    for (int j = 0; j < c.lk; ++j) vmax = std::max(vmax, std::fabs(v[j * e + n])), vmag = std::max(vmag, vm[j * e + n]);
    t[n] = vmax * ((4.0 * rss(dh + 2 * e) + 8) * kEps * a + (3.0 * rss(c.lk) + 12) * kEps) +
           rss(e + 2) * kEps * vmag;
  }
  double worst = 0, max_tol = 0, max_out = 0;
  for (int i = 0; i < c.lq; ++i)
    for (int o = 0; o < e; ++o) {
      // |o| <= max|v| per column (convex combination), so |o . w| is bounded by sum vmax |w|.
      double prop = 0, mag = std::fabs(out_b[o]);
      for (int n = 0; n < e; ++n) {
        double vmax = 0;
        for (int j = 0; j < c.lk; ++j) vmax = std::max(vmax, std::fabs(v[j * e + n]));
        prop += t[n] * std::fabs(out_w[o * static_cast<size_t>(e) + n]);
        mag += vmax * std::fabs(out_w[o * static_cast<size_t>(e) + n]);
      }
      // Both sides carry rounding: the reference's own float outputs are within eps of exact.
      const double base = c.residual ? std::fabs(res[i * e + o]) : 0.0;
      const double tol = prop + rss(e + 4) * kEps * mag + 2 * kEps * (base + std::fabs(want[i * e + o]));
      const double err = std::fabs(got[i * e + o] - want[i * e + o]);
      ASSERT_LE(err, tol) << "row " << i << " col " << o;
      worst = std::max(worst, err / tol);
      max_tol = std::max(max_tol, tol);
      max_out = std::max(max_out, std::fabs(double(want[i * e + o])));
    }
  // The bound is worst-case (every rounding aligned), so it must still be far below the output
  // scale for the test to catch a real defect (a wrong head, bias or position term is O(0.1)).
  EXPECT_LT(max_tol, 2e-2 * max_out);
  std::printf("  max tolerance %.2g of max |out| %.2g;", max_tol, max_out);
  std::printf("  mha %dx%d e%d h%d self %d pos %d/%d res %d: worst error / tolerance %.4f\n",
              c.lq, c.lk, e, c.heads, c.self, c.qpos, c.kpos, c.residual, worst);
}

}  // namespace

TEST_P(AttentionSimd, MhaPackedMatchesMhaRef) {
  k::ThreadPool pool(k::ThreadPoolOptions{2});
  const MhaCase cases[] = {
      {40, 40, 64, 4, true, true, true, false},     // encoder self-attn: q = k = x + pos
      {40, 40, 64, 4, true, false, false, true},    // SBAE self-attn: one q|k|v GEMM
      {10, 37, 256, 8, false, true, true, true},    // decoder cross-attn: q + qpos, k = mem + pos
      {10, 37, 64, 2, false, true, false, false},   // k without position: one k|v GEMM
      {12, 1, 128, 8, false, false, false, true},   // SBAE cross-attn: one memory token
      {10, 10, 256, 8, true, true, true, false},    // decoder self-attn
      {20, 20, 256, 1, true, false, false, false},  // d_h 256 (SBAE's head width)
  };
  for (const auto& c : cases) {
    run_mha_case(c, nullptr);
    run_mha_case(c, &pool);
  }
}

INSTANTIATE_TEST_SUITE_P(Isa, AttentionSimd, ::testing::ValuesIn(osmi::test::supported_isas()),
                         osmi::test::isa_param_name);
