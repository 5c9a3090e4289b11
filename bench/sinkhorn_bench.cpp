// Log-domain Sinkhorn, 10x10 and 1000 iterations in float64 (spec §11; eval-loop shape): ours
// per ISA (single problem, and batched across problems), the scalar reference sinkhorn_log_ref,
// and a plain Eigen implementation of the same algorithm. POT's ot.bregman.sinkhorn_log on the
// same problems: bench/sinkhorn_bench.py. Time per problem; `iters` is the iteration count run
// (1000 unless a problem converged to 1e-9 first, the same for every implementation).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "osmi/kernels/dispatch.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/sinkhorn.h"
#include "sinkhorn_problems.h"
#if __has_include(<eigen3/Eigen/Core>)
#include <eigen3/Eigen/Core>
#define OSMI_HAVE_EIGEN 1
#endif

namespace k = osmi::kernels;
namespace b = osmi::bench;

namespace {

constexpr double kReg = 0.01, kTol = 1e-9;
constexpr int kIter = 1000, kProblems = 64;

const std::vector<b::SinkhornProblem>& problems(int n) {
  static std::vector<b::SinkhornProblem> p10, pn;
  auto& v = n == 10 ? p10 : pn;
  if (v.empty() || v[0].n1 != n)
    for (int i = 0; i < kProblems; ++i) v.push_back(b::sinkhorn_problem(n, n, i));
  return v;
}

void bm_ref(benchmark::State& st, int n) {
  const auto& ps = problems(n);
  std::vector<double> s(k::sinkhorn_scratch_doubles(n, n));
  size_t i = 0;
  double iters = 0;
  for (auto _ : st) {
    const auto& p = ps[i++ % ps.size()];
    const auto r = k::sinkhorn_log_ref(n, n, p.a.data(), p.b.data(), p.cost.data(), kReg, kIter, kTol, s.data());
    iters += r.iterations;
    benchmark::DoNotOptimize(r);
  }
  st.counters["iters"] = iters / static_cast<double>(st.iterations());
}

void bm_ours(benchmark::State& st, int n, k::Isa isa) {
  if (!k::set_isa(isa)) return st.SkipWithError("ISA not supported here");
  const auto& ps = problems(n);
  std::vector<double> s(k::sinkhorn_log_scratch_doubles(n, n));
  size_t i = 0;
  double iters = 0;
  for (auto _ : st) {
    const auto& p = ps[i++ % ps.size()];
    const auto r = k::sinkhorn_log(n, n, p.a.data(), p.b.data(), p.cost.data(), kReg, kIter, kTol, s.data());
    iters += r.iterations;
    benchmark::DoNotOptimize(r);
  }
  st.counters["iters"] = iters / static_cast<double>(st.iterations());
}

void bm_ours_f32(benchmark::State& st, int n, k::Isa isa) {
  if (!k::set_isa(isa)) return st.SkipWithError("ISA not supported here");
  const auto& ps = problems(n);
  std::vector<std::vector<float>> a, bb, c;
  for (const auto& p : ps) {
    a.emplace_back(p.a.begin(), p.a.end());
    bb.emplace_back(p.b.begin(), p.b.end());
    c.emplace_back(p.cost.begin(), p.cost.end());
  }
  std::vector<float> s(k::sinkhorn_log_f32_scratch_floats(n, n));
  size_t i = 0;
  for (auto _ : st) {
    const size_t q = i++ % ps.size();
    const auto r = k::sinkhorn_log_f32(n, n, a[q].data(), bb[q].data(), c[q].data(), float(kReg), kIter,
                                       float(kTol), s.data());
    benchmark::DoNotOptimize(r);
  }
}

// All 64 problems per call; time reported per problem (items = problems).
void bm_batch(benchmark::State& st, int n, k::Isa isa) {
  if (!k::set_isa(isa)) return st.SkipWithError("ISA not supported here");
  const auto& ps = problems(n);
  std::vector<double> a, bb, c;
  for (const auto& p : ps) {
    a.insert(a.end(), p.a.begin(), p.a.end());
    bb.insert(bb.end(), p.b.begin(), p.b.end());
    c.insert(c.end(), p.cost.begin(), p.cost.end());
  }
  std::vector<double> s(k::sinkhorn_log_batch_scratch_doubles(n, n));
  std::vector<k::SinkhornResult> out(ps.size());
  for (auto _ : st) {
    k::sinkhorn_log_batch(static_cast<int>(ps.size()), n, n, a.data(), bb.data(), c.data(), kReg, kIter, kTol,
                          out.data(), s.data());
    benchmark::DoNotOptimize(out.data());
  }
  st.SetItemsProcessed(st.iterations() * static_cast<int64_t>(ps.size()));
  st.counters["us_per_problem"] = benchmark::Counter(static_cast<double>(ps.size()) * 1e-6,
                                                     benchmark::Counter::kIsIterationInvariantRate |
                                                         benchmark::Counter::kInvert);
}

#if defined(OSMI_HAVE_EIGEN)
// A plain Eigen log-domain Sinkhorn, written the way one would with Eigen's array expressions:
// the same schedule, LSE via colwise/rowwise max and exp().sum().
double eigen_sinkhorn(const b::SinkhornProblem& p, int* iters) {
  using A = Eigen::ArrayXXd;
  const int n1 = p.n1, n2 = p.n2;
  const A c = Eigen::Map<const Eigen::Array<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(p.cost.data(), n1, n2);
  const A m = -c / kReg;
  const Eigen::ArrayXd loga = Eigen::Map<const Eigen::ArrayXd>(p.a.data(), n1).log();
  const Eigen::ArrayXd bv = Eigen::Map<const Eigen::ArrayXd>(p.b.data(), n2);
  const Eigen::ArrayXd logb = bv.log();
  Eigen::ArrayXd f = Eigen::ArrayXd::Zero(n1), g = Eigen::ArrayXd::Zero(n2);
  *iters = kIter;
  for (int it = 0; it < kIter; ++it) {
    A z = m.colwise() + f;
    Eigen::ArrayXd zmax = z.colwise().maxCoeff().transpose();
    g = logb - ((z.rowwise() - zmax.transpose()).exp().colwise().sum().transpose().log() + zmax);
    z = m.rowwise() + g.transpose();
    zmax = z.rowwise().maxCoeff();
    f = loga - ((z.colwise() - zmax).exp().rowwise().sum().log() + zmax);
    if (it % 10 == 0) {
      const Eigen::ArrayXd col = ((m.colwise() + f).rowwise() + g.transpose()).exp().colwise().sum().transpose();
      if (std::sqrt((col - bv).square().sum()) < kTol) {
        *iters = it + 1;
        break;
      }
    }
  }
  return (c * ((m.colwise() + f).rowwise() + g.transpose()).exp()).sum();
}

void bm_eigen(benchmark::State& st, int n) {
  const auto& ps = problems(n);
  size_t i = 0;
  for (auto _ : st) {
    int iters;
    benchmark::DoNotOptimize(eigen_sinkhorn(ps[i++ % ps.size()], &iters));
  }
}
#endif

}  // namespace

int main(int argc, char** argv) {
  {  // cross-check with bench/sinkhorn_bench.py, which prints POT's mean loss on the same set
    const auto& ps = problems(10);
    std::vector<double> s(k::sinkhorn_scratch_doubles(10, 10));
    double sum = 0;
    for (const auto& p : ps)
      sum += k::sinkhorn_log_ref(10, 10, p.a.data(), p.b.data(), p.cost.data(), kReg, kIter, kTol, s.data()).cost;
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.15f", sum / static_cast<double>(ps.size()));
    benchmark::AddCustomContext("mean_loss_10x10_ref", buf);
  }
  for (int n : {10, 32}) {
    const std::string sz = std::to_string(n) + "x" + std::to_string(n);
    benchmark::RegisterBenchmark(("sinkhorn_f64/" + sz + "/ref").c_str(), bm_ref, n)->Unit(benchmark::kMicrosecond);
#if defined(OSMI_HAVE_EIGEN)
    benchmark::RegisterBenchmark(("sinkhorn_f64/" + sz + "/eigen").c_str(), bm_eigen, n)->Unit(benchmark::kMicrosecond);
#endif
    const std::pair<k::Isa, const char*> isas[] = {
        {k::Isa::Avx512, "avx512"}, {k::Isa::Avx2, "avx2"}, {k::Isa::Scalar, "scalar"}};
    for (const auto& [isa, name] : isas) {
      benchmark::RegisterBenchmark(("sinkhorn_f64/" + sz + "/ours_" + name).c_str(), bm_ours, n, isa)
          ->Unit(benchmark::kMicrosecond);
      benchmark::RegisterBenchmark(("sinkhorn_f64/" + sz + "/batch64_" + name).c_str(), bm_batch, n, isa)
          ->Unit(benchmark::kMicrosecond);
      benchmark::RegisterBenchmark(("sinkhorn_f32/" + sz + "/ours_" + name).c_str(), bm_ours_f32, n, isa)
          ->Unit(benchmark::kMicrosecond);
    }
  }
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
