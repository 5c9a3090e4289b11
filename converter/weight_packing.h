// Weight packing pass of osmi-convert: rewrites the weights that the optimized CPU kernels read
// pre-packed into their layouts (runtime/include/osmi/format.h), after BN folding and before the
// memory plan. Tensor.shape stays the logical PyTorch shape; Tensor.packing records the layout
// and Tensor.data / bytes() become the packed contents / size.
//   Conv2d weight 0                      -> kPackingConvRowTile12 (kernels::pack_conv_weight)
//   Linear weight 0                      -> kPackingGemmPanel16   (kernels::pack_weight_nk)
//   encoder/decoder in_proj / out_proj / linear1 / linear2 weights
//                                        -> kPackingGemmPanel16, only when d_model % 16 == 0
//                                           (mha_packed slices q|k|v at 16-row panel
//                                           boundaries); otherwise they stay row-major and the
//                                           runtime runs that layer on the reference kernel.
// Biases, norms and weights used as op inputs stay row-major.
#pragma once
#include "graph/ir.h"
#include "osmi/kernels/conv.h"
#include "osmi/status.h"

namespace osmi::convert {

// Works on shapes-only graphs too (sets packing so sizes and the plan are those of the file).
// A weight claimed by two ops in different layouts is an error naming it.
Status pack_weights(graph::Graph* g);

// The kernels' shape of a Conv2d op of the graph: input [cin][h][w], weight [cout][...], kernel
// and stride from its options.
kernels::Conv2dShape conv_shape(const graph::Graph& g, const graph::Op& op);

// `osmi-convert --winograd-weights`: gives every Conv2d the optimized runtime runs as Winograd
// (kernels::conv_winograd_pays: 3x3, stride 1 with >= 16 input channels or stride 2 with >= 64)
// a third weight "<weight name>.winograd_u", [Cout,Cin,4,4] in kPackingWinogradF2x3 (stride 2:
// [Cout,Cin,5,5] in kPackingWinogradF2x3S2; stride 1 where kernels::conv_winograd_tile picks
// F(4x4, 3x3), feature maps from about 32x32: [Cout,Cin,6,6] in kPackingWinogradF4x3), the transform a Session
// would otherwise compute at create (kernels::pack_conv_weight_winograd, the same bits). Run
// before pack_weights, on the row-major weights. Returns the number of tensors added.
Status add_winograd_weights(graph::Graph* g, int* added);

}  // namespace osmi::convert
