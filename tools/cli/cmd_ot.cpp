// osmi ot --source S.npy --target T.npy [--reg E] [--max-iters N] [--tol T] [--json]
// Entropic OT between two uniform point sets with Euclidean cost, spec §11, float64. Target rows
// with a negative coordinate are the GT's -1 padding and are dropped (§11, "use the n valid ones").
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "cli/args.h"
#include "cli/commands.h"
#include "io/npy.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/sinkhorn.h"

namespace osmi::cli {
namespace {

std::vector<double> load_points(const std::string& flag, const std::string& path, int* n) {
  io::NpyArray a;
  Status s = io::read_npy(path, &a);
  if (!s.ok()) throw ArgError(flag + " " + s.message());
  if (a.shape.size() != 2 || a.shape[1] != 2 || a.shape[0] < 1)
    throw ArgError(flag + " " + path + ": expected shape [n,2] with n >= 1");
  if (a.shape[0] > 100000) throw ArgError(flag + " " + path + ": more than 100000 points");
  for (size_t i = 0; i < a.data.size(); ++i)
    if (!std::isfinite(a.data[i]))
      throw ArgError(flag + " " + path + ": non-finite value at point " + std::to_string(i / 2));
  *n = static_cast<int>(a.shape[0]);
  return a.data;
}

}  // namespace

int cmd_ot(const std::vector<std::string>& argv) {
  Args args(argv, {"--source", "--target", "--reg", "--max-iters", "--tol"}, {"--json"});
  if (!args.positional().empty()) throw ArgError("unexpected argument '" + args.positional()[0] + "'");
  int n1 = 0, n2 = 0;
  std::vector<double> src = load_points("--source", args.str("--source"), &n1);
  std::vector<double> dst = load_points("--target", args.str("--target"), &n2);
  // §11: the target is the GT polygon, whose rows padded with -1 (SeqTR) are not vertices.
  const int n_target_rows = n2;
  n2 = kernels::compact_valid_gt_vertices(n2, dst.data());
  if (n2 == 0)
    throw ArgError("--target " + args.str("--target") + ": no valid vertex (every row has a negative coordinate, " +
                   "spec §11's -1 padding)");
  const double reg = args.number("--reg", 0.01, 1e-6, 1e6);
  const long iters = args.integer("--max-iters", 1000, 1, 10000000);
  const double tol = args.number("--tol", 1e-9, 0.0, 1e6);
  if (double(n1) * n2 > 1e8) throw ArgError("problem too large: " + std::to_string(n1) + "x" + std::to_string(n2));

  // The vectorised kernel on the active ISA (OSMI_ISA=scalar forces its scalar path); it runs the
  // reference's exact schedule and stopping rule, differing from sinkhorn_points_ref by rounding only.
  std::vector<double> scratch(kernels::sinkhorn_points_scratch_doubles_simd(n1, n2));
  kernels::SinkhornResult r = kernels::sinkhorn_points(n1, src.data(), n2, dst.data(), reg,
                                                       static_cast<int>(iters), tol, scratch.data());
  if (!std::isfinite(r.cost)) throw std::runtime_error("Sinkhorn produced a non-finite cost (reg too small?)");
  if (args.has("--json")) {
    nlohmann::json j = {{"cost", r.cost}, {"iterations", r.iterations}, {"marginal_error", r.marginal_error},
                        {"reg", reg}, {"n_source", n1}, {"n_target", n2},
                        {"n_target_padding", n_target_rows - n2}};
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("cost %.12g  iterations %d  marginal_error %.3g  (reg %g, %dx%d", r.cost,
                r.iterations, r.marginal_error, reg, n1, n2);
    if (n_target_rows > n2) std::printf("; %d padding target rows dropped", n_target_rows - n2);
    std::printf(")\n");
  }
  return 0;
}

}  // namespace osmi::cli
