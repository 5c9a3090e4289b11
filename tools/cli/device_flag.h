// `--device cpu|cuda|auto` and `--precision tf32|fp32` for the commands that create a Session
// (bench; run should call the same functions), so every tool spells and checks them alike.
// Header-only: the CLI's source list needs no change.
#pragma once
#include <string>

#include "cli/args.h"
#include "osmi/session.h"

namespace osmi::cli {

inline constexpr const char* kDeviceFlag = "--device";
inline constexpr const char* kPrecisionFlag = "--precision";

// Default cpu. A CUDA device that is not there fails later, at Session::create, with its reason.
inline Device parse_device(const Args& args) {
  const std::string v = args.opt(kDeviceFlag).value_or("cpu");
  if (v == "cpu") return Device::kCpu;
  if (v == "cuda") return Device::kCuda;
  if (v == "auto") return Device::kAuto;
  throw ArgError(std::string(kDeviceFlag) + ": expected cpu, cuda or auto, got '" + v + "'");
}

// CUDA GEMM/conv arithmetic; default tf32 (FP32 accumulate). Ignored by the CPU backend.
inline CudaPrecision parse_precision(const Args& args) {
  const std::string v = args.opt(kPrecisionFlag).value_or("tf32");
  if (v == "tf32") return CudaPrecision::kTf32;
  if (v == "fp32") return CudaPrecision::kFp32;
  throw ArgError(std::string(kPrecisionFlag) + ": expected tf32 or fp32, got '" + v + "'");
}

inline const char* device_name(Device d) {
  switch (d) {
    case Device::kCpu: return "cpu";
    case Device::kCuda: return "cuda";
    case Device::kAuto: return "auto";
  }
  return "unknown";
}

}  // namespace osmi::cli
