#include "safetensors.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>

#include "graph/json_strict.h"

namespace osmi::st {
namespace {

using json = nlohmann::json;

struct DTypeInfo {
  const char* name;
  DType dtype;
  size_t size;
};
constexpr DTypeInfo kDTypes[] = {
    {"F64", DType::F64, 8}, {"F32", DType::F32, 4}, {"F16", DType::F16, 2},
    {"BF16", DType::BF16, 2}, {"I64", DType::I64, 8}, {"I32", DType::I32, 4},
    {"I16", DType::I16, 2}, {"I8", DType::I8, 1}, {"U8", DType::U8, 1},
    {"BOOL", DType::BOOL, 1},
};

// Header length above this is refused outright: real headers are a few hundred KiB at most
// (the paper checkpoint's 883 entries take ~100 KiB), and it bounds the JSON parser's work.
constexpr uint64_t kMaxHeaderBytes = 64ull << 20;

Status bad(const std::string& label, const std::string& what) {
  return Status(StatusCode::kInvalidArgument, label + ": " + what);
}

bool mul_overflows(uint64_t a, uint64_t b, uint64_t* out) {
  if (a != 0 && b > std::numeric_limits<uint64_t>::max() / a) return true;
  *out = a * b;
  return false;
}

}  // namespace

const char* dtype_name(DType d) {
  for (const auto& i : kDTypes)
    if (i.dtype == d) return i.name;
  return "?";
}
size_t dtype_size(DType d) {
  for (const auto& i : kDTypes)
    if (i.dtype == d) return i.size;
  return 0;
}

int64_t TensorView::numel() const {
  int64_t n = 1;
  for (int64_t s : shape) n *= s;
  return n;
}

File::File() = default;
File::~File() { release(); }
File::File(File&& o) noexcept { *this = std::move(o); }
File& File::operator=(File&& o) noexcept {
  if (this != &o) {
    release();
    map_ = o.map_;
    map_size_ = o.map_size_;
    tensors_ = std::move(o.tensors_);
    metadata_ = std::move(o.metadata_);
    o.map_ = nullptr;
    o.map_size_ = 0;
  }
  return *this;
}
void File::release() {
  if (map_) munmap(map_, map_size_);
  map_ = nullptr;
  map_size_ = 0;
  tensors_.clear();
  metadata_.clear();
}

const TensorView* File::find(const std::string& name) const {
  auto it = tensors_.find(name);
  return it == tensors_.end() ? nullptr : &it->second;
}

Status File::open(const std::string& path, File* out) {
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return Status(StatusCode::kIoError, path + ": cannot open: " + std::strerror(errno));
  struct stat sb;
  if (fstat(fd, &sb) != 0 || !S_ISREG(sb.st_mode)) {
    ::close(fd);
    return Status(StatusCode::kIoError, path + ": not a regular file");
  }
  size_t size = static_cast<size_t>(sb.st_size);
  if (size < 8) {
    ::close(fd);
    return bad(path, "file is " + std::to_string(size) + " bytes, too short for a safetensors header");
  }
  void* m = mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
  ::close(fd);
  if (m == MAP_FAILED) return Status(StatusCode::kIoError, path + ": mmap failed: " + std::strerror(errno));
  File f;
  Status s = from_buffer(static_cast<const unsigned char*>(m), size, path, &f);
  if (!s.ok()) {
    munmap(m, size);
    return s;
  }
  f.map_ = m;
  f.map_size_ = size;
  *out = std::move(f);
  return Status::Ok();
}

Status File::from_buffer(const unsigned char* data, size_t size, const std::string& label,
                         File* out) {
  if (size < 8) return bad(label, "file is " + std::to_string(size) + " bytes, too short for a safetensors header");
  uint64_t n;
  std::memcpy(&n, data, 8);
  if (n > size - 8)
    return bad(label, "header length " + std::to_string(n) + " runs past the end of the " +
                          std::to_string(size) + "-byte file (truncated?)");
  if (n > kMaxHeaderBytes) return bad(label, "header length " + std::to_string(n) + " is implausibly large");
  if (n < 2) return bad(label, "header length " + std::to_string(n) + " is too small for a JSON object");
  std::string why;
  const char* text = reinterpret_cast<const char*>(data + 8);
  json header = graph::parse_json_strict(text, text + n, &why);
  if (header.is_discarded()) return bad(label, "header " + why);
  if (!header.is_object()) return bad(label, "header is not a JSON object");

  const unsigned char* body = data + 8 + n;
  const uint64_t body_size = size - 8 - n;
  std::map<std::string, TensorView> tensors;
  std::map<std::string, std::string> metadata;
  std::vector<std::pair<uint64_t, uint64_t>> ranges;

  for (auto it = header.begin(); it != header.end(); ++it) {
    const std::string& key = it.key();
    const json& v = it.value();
    if (key == "__metadata__") {
      if (!v.is_object()) return bad(label, "__metadata__ is not an object");
      for (auto m = v.begin(); m != v.end(); ++m) {
        if (!m.value().is_string()) return bad(label, "__metadata__ value '" + m.key() + "' is not a string");
        metadata[m.key()] = m.value().get<std::string>();
      }
      continue;
    }
    if (!v.is_object()) return bad(label, "tensor '" + key + "' entry is not an object");
    auto dt = v.find("dtype");
    auto sh = v.find("shape");
    auto off = v.find("data_offsets");
    if (dt == v.end() || !dt->is_string()) return bad(label, "tensor '" + key + "' has no string dtype");
    if (sh == v.end() || !sh->is_array()) return bad(label, "tensor '" + key + "' has no shape array");
    if (off == v.end() || !off->is_array() || off->size() != 2)
      return bad(label, "tensor '" + key + "' has no [begin, end] data_offsets");
    TensorView t;
    t.name = key;
    const std::string dname = dt->get<std::string>();
    size_t esize = 0;
    for (const auto& i : kDTypes)
      if (dname == i.name) {
        t.dtype = i.dtype;
        esize = i.size;
      }
    if (esize == 0) return bad(label, "tensor '" + key + "' has unknown dtype " + dname);
    uint64_t numel = 1;
    for (const json& d : *sh) {
      if (!d.is_number_unsigned()) return bad(label, "tensor '" + key + "' has a non-integer or negative dimension");
      uint64_t dim = d.get<uint64_t>();
      if (dim > (uint64_t(1) << 40) || mul_overflows(numel, dim, &numel))
        return bad(label, "tensor '" + key + "' shape overflows");
      t.shape.push_back(static_cast<int64_t>(dim));
    }
    uint64_t expect;
    if (mul_overflows(numel, esize, &expect)) return bad(label, "tensor '" + key + "' size overflows");
    if (!(*off)[0].is_number_unsigned() || !(*off)[1].is_number_unsigned())
      return bad(label, "tensor '" + key + "' data_offsets are not non-negative integers");
    uint64_t b = (*off)[0].get<uint64_t>(), e = (*off)[1].get<uint64_t>();
    if (b > e || e > body_size)
      return bad(label, "tensor '" + key + "' data_offsets [" + std::to_string(b) + ", " +
                            std::to_string(e) + "] are outside the " + std::to_string(body_size) +
                            "-byte data section (truncated?)");
    if (e - b != expect)
      return bad(label, "tensor '" + key + "' has " + std::to_string(e - b) + " data bytes, its " +
                            dname + " shape needs " + std::to_string(expect));
    t.data = body + b;
    t.nbytes = static_cast<size_t>(e - b);
    if (t.nbytes) ranges.emplace_back(b, e);
    tensors.emplace(key, std::move(t));
  }
  std::sort(ranges.begin(), ranges.end());
  for (size_t i = 1; i < ranges.size(); ++i)
    if (ranges[i].first < ranges[i - 1].second) return bad(label, "tensor data ranges overlap");
  out->release();
  out->tensors_ = std::move(tensors);
  out->metadata_ = std::move(metadata);
  return Status::Ok();
}

float f16_to_f32(uint16_t h) {
  uint32_t sign = uint32_t(h & 0x8000) << 16;
  uint32_t exp = (h >> 10) & 0x1f;
  uint32_t mant = h & 0x3ff;
  uint32_t bits;
  if (exp == 0) {
    if (mant == 0) {
      bits = sign;
    } else {  // subnormal: renormalise
      int e = -1;
      do {
        ++e;
        mant <<= 1;
      } while ((mant & 0x400) == 0);
      bits = sign | uint32_t(127 - 15 - e) << 23 | (mant & 0x3ff) << 13;
    }
  } else if (exp == 0x1f) {
    bits = sign | 0x7f800000u | mant << 13;
  } else {
    bits = sign | (exp + 127 - 15) << 23 | mant << 13;
  }
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

float bf16_to_f32(uint16_t h) {
  uint32_t bits = uint32_t(h) << 16;
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

template <typename T>
static std::vector<T> convert(const TensorView& t) {
  const size_t n = static_cast<size_t>(t.numel());
  std::vector<T> out(n);
  const unsigned char* p = t.data;
  switch (t.dtype) {
    case DType::F32:
      for (size_t i = 0; i < n; ++i) {
        float v;
        std::memcpy(&v, p + 4 * i, 4);
        out[i] = static_cast<T>(v);
      }
      break;
    case DType::F64:
      for (size_t i = 0; i < n; ++i) {
        double v;
        std::memcpy(&v, p + 8 * i, 8);
        out[i] = static_cast<T>(v);
      }
      break;
    case DType::F16:
    case DType::BF16:
      for (size_t i = 0; i < n; ++i) {
        uint16_t v;
        std::memcpy(&v, p + 2 * i, 2);
        out[i] = static_cast<T>(t.dtype == DType::F16 ? f16_to_f32(v) : bf16_to_f32(v));
      }
      break;
    default:
      return {};
  }
  return out;
}

std::vector<float> to_f32(const TensorView& t) { return convert<float>(t); }
std::vector<double> to_f64(const TensorView& t) { return convert<double>(t); }

TensorOut make_f32(std::vector<int64_t> shape, const std::vector<float>& values) {
  TensorOut t;
  t.dtype = DType::F32;
  t.shape = std::move(shape);
  t.bytes.resize(values.size() * 4);
  if (!values.empty()) std::memcpy(t.bytes.data(), values.data(), t.bytes.size());
  return t;
}

Status write_file(const std::string& path, const std::map<std::string, TensorOut>& tensors,
                  const std::map<std::string, std::string>& metadata) {
  json header = json::object();
  uint64_t offset = 0;
  for (const auto& [name, t] : tensors) {
    uint64_t begin = offset;
    offset += t.bytes.size();
    header[name] = {{"dtype", dtype_name(t.dtype)}, {"shape", t.shape}, {"data_offsets", {begin, offset}}};
  }
  if (!metadata.empty()) header["__metadata__"] = metadata;
  std::string text = header.dump();
  while (text.size() % 8) text.push_back(' ');
  std::ofstream f(path, std::ios::binary);
  if (!f) return Status(StatusCode::kIoError, path + ": cannot create");
  uint64_t n = text.size();
  f.write(reinterpret_cast<const char*>(&n), 8);
  f.write(text.data(), static_cast<std::streamsize>(text.size()));
  for (const auto& [name, t] : tensors)
    f.write(reinterpret_cast<const char*>(t.bytes.data()), static_cast<std::streamsize>(t.bytes.size()));
  if (!f) return Status(StatusCode::kIoError, path + ": write failed");
  return Status::Ok();
}

}  // namespace osmi::st
