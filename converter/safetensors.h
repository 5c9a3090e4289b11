// Reader for the safetensors exchange format (spec §6.3): u64 LE header length N, N bytes of JSON,
// then the raw little-endian row-major tensor data. The file is untrusted: File::open validates the
// header length against the file size, every dtype, shape and data_offsets pair (in range,
// non-overlapping, size == product(shape) * dtype size) before any tensor is exposed.
#pragma once
#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "osmi/status.h"

namespace osmi::st {

enum class DType { F64, F32, F16, BF16, I64, I32, I16, I8, U8, BOOL };
const char* dtype_name(DType d);
size_t dtype_size(DType d);

struct TensorView {
  std::string name;
  DType dtype = DType::F32;
  std::vector<int64_t> shape;
  const unsigned char* data = nullptr;  // into the mapping; unaligned in general
  size_t nbytes = 0;
  int64_t numel() const;
};

class File {
 public:
  File();
  ~File();
  File(File&&) noexcept;
  File& operator=(File&&) noexcept;
  // mmaps `path` read-only and validates it; errors are one line naming the file and problem.
  static Status open(const std::string& path, File* out);
  // Same validation over a caller-owned buffer (kept alive by the caller).
  static Status from_buffer(const unsigned char* data, size_t size, const std::string& label,
                            File* out);

  const std::map<std::string, TensorView>& tensors() const { return tensors_; }
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  const TensorView* find(const std::string& name) const;

 private:
  void release();
  void* map_ = nullptr;
  size_t map_size_ = 0;
  std::map<std::string, TensorView> tensors_;
  std::map<std::string, std::string> metadata_;
};

// Element conversions (little-endian host). to_f32 accepts F32/F16/BF16/F64; to_f64 accepts
// F64/F32/F16/BF16. Other dtypes return an empty vector (callers check dtype first).
std::vector<float> to_f32(const TensorView& t);
std::vector<double> to_f64(const TensorView& t);
float f16_to_f32(uint16_t h);
float bf16_to_f32(uint16_t h);

// Writer, for tests and tools: tensors are written in map order with 8-byte aligned data.
struct TensorOut {
  DType dtype = DType::F32;
  std::vector<int64_t> shape;
  std::vector<unsigned char> bytes;
};
TensorOut make_f32(std::vector<int64_t> shape, const std::vector<float>& values);
Status write_file(const std::string& path, const std::map<std::string, TensorOut>& tensors,
                  const std::map<std::string, std::string>& metadata);

}  // namespace osmi::st
