// NumPy .npy reader/writer (format version 1.0, spec §16): little-endian float32 or float64,
// C order. The file is untrusted: magic, version, header dictionary, dtype, order, shape and
// the data length are all checked, with one-line errors naming the file.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "osmi/status.h"

namespace osmi::io {

struct NpyArray {
  std::vector<int64_t> shape;
  std::vector<double> data;  // converted to double; float32 files are exact in double
  bool was_float32 = false;
  int64_t numel() const;
};

Status read_npy(const std::string& path, NpyArray* out);
Status parse_npy(const std::string& bytes, const std::string& label, NpyArray* out);
// Writes float32 ("<f4") or float64 ("<f8") arrays.
Status write_npy(const std::string& path, const std::vector<int64_t>& shape,
                 const std::vector<double>& data, bool as_float32);

}  // namespace osmi::io
