// Host-callable launchers of the CUDA kernels, one per plan step type (cuda_plan.h). Each
// enqueues on `stream` (also while the stream is being captured into a CUDA graph) and returns
// the launch's error (cudaGetLastError), so the backend can name the failing op.
#pragma once
#include <cuda_runtime_api.h>

#include "cuda/cuda_plan.h"

namespace osmi::cuda {

// tf32: tensor-core TF32 inputs with FP32 accumulation (WMMA m16n16k8); else FP32 CUDA cores.
cudaError_t launch_gemm(const GemmStep& s, bool tf32, cudaStream_t stream);
cudaError_t launch_attention(const AttentionStep& s, cudaStream_t stream);
cudaError_t launch_layernorm(const LayerNormStep& s, cudaStream_t stream);
cudaError_t launch_groupnorm(const GroupNormStep& s, cudaStream_t stream);
cudaError_t launch_avgpool(const AvgPoolStep& s, cudaStream_t stream);
cudaError_t launch_to_tokens(const ToTokensStep& s, cudaStream_t stream);
cudaError_t launch_posenc(const PosEncStep& s, cudaStream_t stream);
cudaError_t launch_sigmoid(const SigmoidStep& s, cudaStream_t stream);
cudaError_t launch_max(const MaxStep& s, cudaStream_t stream);
cudaError_t launch_fill(const FillStep& s, cudaStream_t stream);
cudaError_t launch_sinkhorn(const SinkhornStep& s, cudaStream_t stream);

}  // namespace osmi::cuda
