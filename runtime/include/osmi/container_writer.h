// Writes the .osmi container of format.h around an already finished FlatBuffer and a weights
// data section: header, zero padding to kDataAlignment, data, and the whole-file XXH64 checksum.
// Used by osmi-convert and by tests that build models in memory.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "osmi/status.h"

namespace osmi {

// The complete container image. Weight tensor offsets in the FlatBuffer are relative to the
// data section, so the caller lays out `data` with each weight at a multiple of 64.
std::vector<uint8_t> build_container(const uint8_t* flatbuffer, size_t fb_size,
                                     const uint8_t* data, size_t data_size);

// Same image written to `path` (truncating). kIoError names the path and the failing call.
Status write_container(const std::string& path, const uint8_t* flatbuffer, size_t fb_size,
                       const uint8_t* data, size_t data_size);

}  // namespace osmi
