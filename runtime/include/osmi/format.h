// The .osmi container: shared by the converter (writer) and the runtime (reader).
//
//   offset 0   FileHeader (64 bytes, little-endian)
//   offset 64  FlatBuffer (schema runtime/schema/osmi_model.fbs, identifier "OSMI")
//   zero pad   to a multiple of kDataAlignment
//   data_off   weights data section; every weight tensor offset is relative to data_off and
//              a multiple of kDataAlignment, so the mmapped file is used in place.
//
// The checksum is XXH64 (seed 0) over the whole file with the 8 checksum bytes read as zero, so a
// flipped byte anywhere (header, FlatBuffer, padding or weights) is detected.
#pragma once
#include <cstddef>
#include <cstdint>

namespace osmi::format {

inline constexpr char kMagic[8] = {'O', 'S', 'M', 'I', 'M', 'D', 'L', '\0'};
inline constexpr uint32_t kContainerVersion = 1;
inline constexpr uint32_t kSchemaVersion = 1;     // Model.schema_version this build reads
inline constexpr uint64_t kHeaderSize = 64;
inline constexpr uint64_t kDataAlignment = 64;
inline constexpr uint64_t kArenaAlignment = 64;
// Kernels may read (never write) up to this many bytes past the end of an arena tensor.
inline constexpr uint64_t kArenaOverreadPad = 64;

// Weight layout ids (Tensor.packing). The runtime refuses a weight whose packing its kernels
// do not understand rather than silently repacking.
inline constexpr uint32_t kPackingRowMajor = 0;   // PyTorch layout as in the state_dict (BN folded)
// kernels/gemm.h panels of 16 output rows x K (zero-padded); shape stays the logical [N,K] (or
// [Cout,Cin,k,k]), size is ceil(N/16)*16*K floats.
inline constexpr uint32_t kPackingGemmPanel16 = 1;
// kernels/conv.h: a Conv weight [Cout,Cin,k,k] as tiles of 12 output channels, each k-major over
// Cin*k*k (zero rows past Cout); shape stays logical, size is ceil(Cout/12)*12*Cin*k*k floats.
inline constexpr uint32_t kPackingConvRowTile12 = 2;
// kernels/conv_winograd.h: the Winograd F(2x2, 3x3) matrices U = G g Gᵀ of a 3x3 Conv weight,
// written by `osmi-convert --winograd-weights` as an optional third Conv2d weight so a Session
// maps them instead of converting at create. Logical shape [Cout,Cin,4,4] (one 4x4 U per
// channel pair); stored as 16 planes of 12-channel tiles, 16*ceil(Cout/12)*12*Cin floats.
inline constexpr uint32_t kPackingWinogradF2x3 = 3;
// The same for a 3x3 stride-2 Conv weight: conv_winograd.h's stride-2 transform (5x5 U per
// channel pair). Logical shape [Cout,Cin,5,5]; stored as 25 planes of 12-channel tiles,
// 25*ceil(Cout/12)*12*Cin floats.
inline constexpr uint32_t kPackingWinogradF2x3S2 = 4;
// The same for a 3x3 stride-1 Conv weight by Winograd F(4x4, 3x3) (conv_winograd.h,
// WinoTile::k4x4; what the runtime runs where the feature map is wide enough): logical shape
// [Cout,Cin,6,6]; stored as 36 planes of 12-channel tiles, 36*ceil(Cout/12)*12*Cin floats.
inline constexpr uint32_t kPackingWinogradF4x3 = 5;
// The Winograd packing of a 3x3 conv of this stride by F(2x2, 3x3) (0: none).
inline constexpr uint32_t winograd_packing_for_stride(int stride) {
  return stride == 1 ? kPackingWinogradF2x3 : stride == 2 ? kPackingWinogradF2x3S2 : 0;
}
inline constexpr bool is_winograd_packing(uint32_t p) {
  return p == kPackingWinogradF2x3 || p == kPackingWinogradF2x3S2 || p == kPackingWinogradF4x3;
}
// Whether a 3x3 conv of this stride may carry a U in packing p: stride 1 either tile's, stride 2
// the polyphase one's.
inline constexpr bool winograd_packing_fits_stride(uint32_t p, int stride) {
  return stride == 1 ? p == kPackingWinogradF2x3 || p == kPackingWinogradF4x3
                     : stride == 2 && p == kPackingWinogradF2x3S2;
}
// The side of a stored U's patch in packing p (its shape [Cout,Cin,side,side]; 0: not Winograd).
inline constexpr int winograd_packing_patch(uint32_t p) {
  return p == kPackingWinogradF2x3 ? 4 : p == kPackingWinogradF2x3S2 ? 5 : p == kPackingWinogradF4x3 ? 6 : 0;
}
// Its inverse: the packing that stores a U of this patch side (kernels::conv_winograd_patch of
// the conv's stride and tile; 0: none).
inline constexpr uint32_t winograd_packing_of_patch(int side) {
  return side == 4 ? kPackingWinogradF2x3 : side == 5 ? kPackingWinogradF2x3S2 : side == 6 ? kPackingWinogradF4x3 : 0;
}
static_assert(winograd_packing_of_patch(winograd_packing_patch(kPackingWinogradF2x3)) == kPackingWinogradF2x3 &&
              winograd_packing_of_patch(winograd_packing_patch(kPackingWinogradF2x3S2)) == kPackingWinogradF2x3S2 &&
              winograd_packing_of_patch(winograd_packing_patch(kPackingWinogradF4x3)) == kPackingWinogradF4x3 &&
              winograd_packing_of_patch(3) == 0);

struct FileHeader {
  char magic[8];
  uint32_t container_version;
  uint32_t header_size;        // = kHeaderSize
  uint64_t flatbuffer_offset;  // = kHeaderSize
  uint64_t flatbuffer_size;
  uint64_t data_offset;        // multiple of kDataAlignment, >= flatbuffer_offset + flatbuffer_size
  uint64_t data_size;
  uint64_t file_size;          // data_offset + data_size
  uint64_t checksum;           // XXH64 of the file with this field zeroed
};
static_assert(sizeof(FileHeader) == kHeaderSize, "header must be 64 bytes");
inline constexpr size_t kChecksumFieldOffset = 56;

// Streaming XXH64 (Yann Collet's public algorithm, reimplemented), so the writer can hash while
// writing and the reader can hash an mmapped file without copies.
class Xxh64 {
 public:
  explicit Xxh64(uint64_t seed = 0);
  void update(const void* data, size_t len);
  uint64_t digest() const;

 private:
  uint64_t v_[4];
  uint64_t total_ = 0;
  unsigned char buf_[32];
  size_t buf_len_ = 0;
  uint64_t seed_;
};

// Checksum of a whole container image in memory, reading the checksum field as zero.
uint64_t container_checksum(const unsigned char* file, size_t size);

inline constexpr uint64_t align_up(uint64_t v, uint64_t a) { return (v + a - 1) / a * a; }

}  // namespace osmi::format
