// Whether a CUDA device is visible, and why not, for the GPU tests' skip messages.
#pragma once
#include <string>

#include <cuda_runtime_api.h>

namespace osmi::test {

// Empty when a device is visible; else the reason (cudaGetErrorString or "0 devices").
inline std::string no_gpu_reason() {
  int n = 0;
  const cudaError_t err = cudaGetDeviceCount(&n);
  if (err != cudaSuccess) {
    (void)cudaGetLastError();
    return cudaGetErrorString(err);
  }
  return n > 0 ? std::string() : std::string("cudaGetDeviceCount found 0 devices");
}

}  // namespace osmi::test
