// Test oracle for the CUDA plan: executes each step of a cuda::Plan on the host, with plain
// loops written from the step contracts in runtime/src/cuda/cuda_plan.h (the weight read through
// packed_index, the im2col / token B operand, the epilogue order, the scratch layouts). A plan
// built over host bases (arena, mapped weights, a host scratch) and run here must reproduce the
// CPU backend: that checks the binding (pointer wiring, the expansion of attention and the
// transformer layers, residual placement, q|k|v row offsets) without a GPU. The device kernels
// implement the same contracts; tests/cuda/cuda_parity_test.cpp compares them on a GPU.
#pragma once
#include "cuda/cuda_plan.h"

namespace osmi::test {

void run_plan_on_host(const cuda::Plan& plan);

}  // namespace osmi::test
