// Per-op MAC counts recomputed from the verified graph's shapes with the spec §1 rules
// (Conv2d/Linear weight uses plus the QK^T and AV matmuls), independent of the converter's
// stored total, and the arena lower bound check.
#pragma once
#include <cstdint>

namespace osmi::fb { struct Model; struct Op; }

namespace osmi::cli {

uint64_t op_macs(const fb::Model& m, const fb::Op& op);
uint64_t graph_macs(const fb::Model& m);
// Scalars in Weight tensors (after BN folding), not counting stored Winograd transforms.
uint64_t weight_scalars(const fb::Model& m);
// Bytes of the stored Winograd transforms (osmi-convert --winograd-weights); their count in *tensors.
uint64_t winograd_weight_bytes(const fb::Model& m, int* tensors);

}  // namespace osmi::cli
