#include "io/npy.h"

#include <cctype>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>

namespace osmi::io {
namespace {

Status bad(const std::string& label, const std::string& what) {
  return Status(StatusCode::kInvalidArgument, label + ": " + what);
}

// Finds `'key': <value>` in the header dict and returns the raw value text.
bool dict_value(const std::string& h, const std::string& key, std::string* value) {
  std::string pat = "'" + key + "'";
  size_t p = h.find(pat);
  if (p == std::string::npos) return false;
  p = h.find(':', p + pat.size());
  if (p == std::string::npos) return false;
  ++p;
  while (p < h.size() && std::isspace(static_cast<unsigned char>(h[p]))) ++p;
  if (p >= h.size()) return false;
  size_t e;
  if (h[p] == '(') {
    e = h.find(')', p);
    if (e == std::string::npos) return false;
    ++e;
  } else if (h[p] == '\'') {
    e = h.find('\'', p + 1);
    if (e == std::string::npos) return false;
    ++e;
  } else {
    e = p;
    while (e < h.size() && h[e] != ',' && h[e] != '}') ++e;
  }
  *value = h.substr(p, e - p);
  while (!value->empty() && std::isspace(static_cast<unsigned char>(value->back()))) value->pop_back();
  return true;
}

}  // namespace

int64_t NpyArray::numel() const {
  int64_t n = 1;
  for (int64_t s : shape) n *= s;
  return n;
}

Status parse_npy(const std::string& b, const std::string& label, NpyArray* out) {
  static const char kMagic[] = "\x93NUMPY";
  if (b.size() < 10 || std::memcmp(b.data(), kMagic, 6) != 0)
    return bad(label, "not a .npy file (bad magic)");
  if (b[6] != 1 || b[7] != 0)
    return bad(label, "unsupported .npy format version " + std::to_string(int(uint8_t(b[6]))) + "." +
                          std::to_string(int(uint8_t(b[7]))) + " (need 1.0)");
  uint16_t hlen = uint16_t(uint8_t(b[8])) | uint16_t(uint8_t(b[9])) << 8;
  if (size_t(10) + hlen > b.size()) return bad(label, "header length runs past the end of the file");
  const std::string h = b.substr(10, hlen);
  std::string descr, order, shape;
  if (!dict_value(h, "descr", &descr) || !dict_value(h, "fortran_order", &order) ||
      !dict_value(h, "shape", &shape))
    return bad(label, "header dictionary lacks descr, fortran_order or shape");
  size_t esize;
  if (descr == "'<f4'") {
    esize = 4;
    out->was_float32 = true;
  } else if (descr == "'<f8'") {
    esize = 8;
    out->was_float32 = false;
  } else {
    return bad(label, "dtype " + descr + " is not little-endian float32 ('<f4') or float64 ('<f8')");
  }
  if (order != "False") return bad(label, "Fortran-order arrays are not supported (need C order)");
  if (shape.size() < 2 || shape.front() != '(' || shape.back() != ')')
    return bad(label, "malformed shape " + shape);
  out->shape.clear();
  std::string inner = shape.substr(1, shape.size() - 2);
  size_t p = 0;
  uint64_t numel = 1;
  while (p < inner.size()) {
    while (p < inner.size() && (std::isspace(static_cast<unsigned char>(inner[p])) || inner[p] == ',')) ++p;
    if (p >= inner.size()) break;
    size_t e = p;
    while (e < inner.size() && std::isdigit(static_cast<unsigned char>(inner[e]))) ++e;
    if (e == p || e - p > 12) return bad(label, "malformed shape " + shape);
    uint64_t d = std::stoull(inner.substr(p, e - p));
    if (d != 0 && numel > (std::numeric_limits<uint64_t>::max() / 16) / d)
      return bad(label, "shape " + shape + " is too large");
    numel *= d;
    out->shape.push_back(static_cast<int64_t>(d));
    p = e;
  }
  const size_t data_off = 10 + hlen;
  const uint64_t need = numel * esize;
  if (b.size() - data_off != need)
    return bad(label, "has " + std::to_string(b.size() - data_off) + " data bytes, shape " + shape +
                          " needs " + std::to_string(need));
  out->data.resize(static_cast<size_t>(numel));
  const char* d = b.data() + data_off;
  for (size_t i = 0; i < out->data.size(); ++i) {
    if (esize == 4) {
      float v;
      std::memcpy(&v, d + 4 * i, 4);
      out->data[i] = v;
    } else {
      std::memcpy(&out->data[i], d + 8 * i, 8);
    }
  }
  return Status::Ok();
}

Status read_npy(const std::string& path, NpyArray* out) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return Status(StatusCode::kIoError, path + ": cannot open");
  f.seekg(0, std::ios::end);
  std::streamoff size = f.tellg();
  if (size < 0 || size > (std::streamoff(1) << 32)) return bad(path, "file size is unreasonable");
  f.seekg(0);
  std::string bytes(static_cast<size_t>(size), '\0');
  f.read(bytes.data(), size);
  if (!f) return Status(StatusCode::kIoError, path + ": read failed");
  return parse_npy(bytes, path, out);
}

Status write_npy(const std::string& path, const std::vector<int64_t>& shape,
                 const std::vector<double>& data, bool as_float32) {
  std::string sh = "(";
  for (size_t i = 0; i < shape.size(); ++i) sh += std::to_string(shape[i]) + (shape.size() == 1 ? "," : (i + 1 < shape.size() ? ", " : ""));
  sh += ")";
  std::string h = std::string("{'descr': '") + (as_float32 ? "<f4" : "<f8") +
                  "', 'fortran_order': False, 'shape': " + sh + ", }";
  while ((10 + h.size() + 1) % 64) h.push_back(' ');
  h.push_back('\n');
  std::ofstream f(path, std::ios::binary);
  if (!f) return Status(StatusCode::kIoError, path + ": cannot create");
  f.write("\x93NUMPY\x01\x00", 8);
  uint16_t hl = static_cast<uint16_t>(h.size());
  char hb[2] = {char(hl & 0xff), char(hl >> 8)};
  f.write(hb, 2);
  f.write(h.data(), static_cast<std::streamsize>(h.size()));
  for (double v : data) {
    if (as_float32) {
      float x = static_cast<float>(v);
      f.write(reinterpret_cast<const char*>(&x), 4);
    } else {
      f.write(reinterpret_cast<const char*>(&v), 8);
    }
  }
  return f ? Status::Ok() : Status(StatusCode::kIoError, path + ": write failed");
}

}  // namespace osmi::io
