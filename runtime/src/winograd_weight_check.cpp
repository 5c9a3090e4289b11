// check_winograd_weights (model_checks.h): a Conv2d's optional Winograd U, written by
// `osmi-convert --winograd-weights`, against the op's own weight. The container checksum already
// proves the file is what its writer wrote; this proves the writer's U is this runtime's
// transform of that weight in this runtime's layout (a converter of another version, or
// another tool, could write a different one, and the Winograd path would then compute with
// other weights than the direct and reference paths, silently). Redoing the whole transform
// would cost what converting at create costs, which is what the stored U exists to avoid, so
// the check samples channel pairs: the corners, the middle and pseudo-random pairs, each
// compared bit for bit (the transform is deterministic, computed in double, rounded once, and
// built without floating-point contraction so every target computes the same bits).
#include <cstdint>
#include <string>

#include "model_checks.h"
#include "osmi/kernels/conv_winograd.h"

namespace osmi::detail {

Status check_winograd_weights(const fb::Model& m, const unsigned char* data) {
  constexpr int kRandomPairs = 8;
  const auto& tensors = *m.tensors();
  for (uint32_t i = 0; i < m.ops()->size(); ++i) {
    const fb::Op& op = *m.ops()->Get(i);
    if (op.options_type() != fb::OpOptions::Conv2dOptions || !op.weights() || op.weights()->size() != 3)
      continue;
    const fb::Tensor& w = *tensors.Get(op.weights()->Get(0));
    const fb::Tensor& u = *tensors.Get(op.weights()->Get(2));
    const int cout = static_cast<int>(w.shape()->Get(0)), cin = static_cast<int>(w.shape()->Get(1));
    // check_conv matched the U's packing to the op's stride before this runs.
    const int stride = u.packing() == format::kPackingWinogradF2x3S2 ? 2 : 1;
    const kernels::WinoTile tile =
        u.packing() == format::kPackingWinogradF4x3 ? kernels::WinoTile::k4x4 : kernels::WinoTile::k2x2;
    const kernels::Conv2dShape cs{cin, 1, 1, cout, 3, stride};
    const bool tiles12 = w.packing() == format::kPackingConvRowTile12;
    const float* wp = reinterpret_cast<const float*>(data + w.offset());
    const float* up = reinterpret_cast<const float*>(data + u.offset());
    uint64_t state = 0x9E3779B97F4A7C15ull ^ i;  // fixed per op: a failure reproduces
    auto next = [&state](int n) {
      state = state * 6364136223846793005ull + 1442695040888963407ull;
      return static_cast<int>((state >> 33) % static_cast<uint64_t>(n));
    };
    const int fixed[][2] = {{0, 0}, {cout - 1, cin - 1}, {cout - 1, 0}, {0, cin - 1}, {cout / 2, cin / 2}};
    auto check = [&](int co, int ci) -> Status {
      if (kernels::conv_winograd_u_matches(cs, wp, tiles12, up, co, ci, tile)) return Status::Ok();
      return Status(StatusCode::kInvalidModel,
                    op_label(m, static_cast<int>(i)) + ": weight 2 '" + u.name()->str() +
                        "' is not the Winograd transform of weight 0 '" + w.name()->str() +
                        "' (output channel " + std::to_string(co) + ", input channel " +
                        std::to_string(ci) + " differ): convert the model again");
    };
    for (const auto& p : fixed) OSMI_RETURN_IF_ERROR(check(p[0], p[1]));
    for (int r = 0; r < kRandomPairs; ++r) {
      const int co = next(cout);
      OSMI_RETURN_IF_ERROR(check(co, next(cin)));
    }
  }
  return Status::Ok();
}

}  // namespace osmi::detail
