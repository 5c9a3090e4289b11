// Load-time verification of a .osmi image, in passes:
//   check_container: header fields, sizes, checksum, FlatBuffers identifier + verifier, schema
//                    version. Nothing in the FlatBuffer is read before this passes.
//   check_graph:     semantic checks on the verified FlatBuffer: tensors (dtype, shape, size,
//                    offsets inside the data section / arena), model inputs/outputs, every op's
//                    arity and shapes (check_op), def-before-use and the memory plan (no two
//                    arena tensors share bytes while both are live).
//   check_config:    the config table in range and consistent with the graph inputs/output.
//   check_winograd_weights: sampled data check of the optional pre-transformed Winograd
//                    weights against the weights they were transformed from.
// Every failure is a kInvalidModel Status with a one-line message naming the problem.
//
// Memory-plan rule the converter must follow: an arena tensor is live over the inclusive op
// range [first, last], where first is the op that writes it (-1 for model inputs, which are
// written before op 0) and last the final op that reads it (ops.size() for model outputs, read
// after the run); a Scratch tensor is live during its one op only. Two tensors whose ranges
// intersect must not share a byte. Since an op's inputs and outputs are live at that op, no op
// runs in place. Each arena tensor is written by at most one op (SSA).
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "osmi/format.h"
#include "osmi/osmi_model_generated.h"
#include "osmi/status.h"

namespace osmi::detail {

struct ContainerView {
  format::FileHeader header{};
  const fb::Model* root = nullptr;
  const unsigned char* data = nullptr;  // weights section
};

Status check_container(const unsigned char* image, size_t size, bool verify_checksum,
                       ContainerView* out);

// `data_size`: bytes of the weights section every Weight tensor must fit in.
Status check_graph(const fb::Model& model, uint64_t data_size);

// After check_graph: when the model has a config table (osmi-convert always writes one), its
// fields are in range and agree with the graph's inputs (img, seg, h_llp, h_vci, ova_feats) and
// output (vertices), which the Pipeline sizes by them (config_check.cpp).
Status check_config(const fb::Model& model);

// After check_graph, with the weights section `data`: each Conv2d's optional Winograd U
// (weight 2) is this runtime's transform of its weight 0, on sampled channel pairs, bit for bit
// (winograd_weight_check.cpp).
Status check_winograd_weights(const fb::Model& model, const unsigned char* data);

// Arity, tensor kinds and shapes of op `index` against its options (schema comments), including
// the scratch size the kernels need. Assumes check_graph's tensor pass succeeded (indices of the
// op are checked here before use).
Status check_op(const fb::Model& model, int index);

// "Conv2d" for fb::OpOptions::Conv2dOptions; "unknown" outside the union.
std::string op_type_name(fb::OpOptions type);
// "op 3 'name' (Conv2d)", the prefix of every op error message.
std::string op_label(const fb::Model& model, int index);
// Bytes per element; 0 for an unknown dtype.
size_t dtype_size(fb::DType dtype);

// The kResourceExhausted Status the public entry points (Model::load/from_buffer,
// Session::create, Pipeline::create) return when an allocation inside them throws
// std::bad_alloc: "out of memory while <what>[ '<name>'][ (<arena_bytes>-byte arena)]". Never
// throws: if even the message cannot be allocated it is just "out of memory" (fits std::string's
// small buffer, so it needs no heap).
Status out_of_memory(const char* what, std::string_view name, size_t arena_bytes) noexcept;
// "[2,3,4]"
std::string shape_text(const std::vector<int64_t>& dims);

// "RowMajor", "GemmPanel16", "ConvRowTile12", "WinogradF2x3" (format.h kPacking*), "unknown"
// otherwise.
const char* packing_name(uint32_t packing);
// Stored bytes of an F32 weight of logical `shape` in `packing`: product(shape)*4 for RowMajor,
// ceil(shape[0]/16)*16*product(shape[1:])*4 for GemmPanel16 (rank >= 2) and
// ceil(shape[0]/12)*12*product(shape[1:])*4 for ConvRowTile12 (rank 4) and WinogradF2x3 (rank
// 4, [Cout,Cin,4,4]). False on an unknown
// packing, a wrong rank, a non-positive dim or a size that overflows (>= 2^62).
bool packed_weight_bytes(uint32_t packing, const std::vector<int64_t>& shape, uint64_t* bytes);

// Scratch bytes the Sinkhorn op needs: float64 copies of both point sets, then the kernel's own.
size_t sinkhorn_op_scratch_bytes(int n1, int n2);

}  // namespace osmi::detail

// Early return of a failed Status (load-time code only).
#define OSMI_RETURN_IF_ERROR(expr)      \
  do {                                  \
    ::osmi::Status osmi_status_ = (expr); \
    if (!osmi_status_.ok()) return osmi_status_; \
  } while (0)
