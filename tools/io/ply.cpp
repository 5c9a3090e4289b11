#include "io/ply.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <map>
#include <sstream>

#include "osmi/kernels/select_nearest.h"

namespace osmi::io {
namespace {

enum class PType { I8, U8, I16, U16, I32, U32, F32, F64, Invalid };

PType parse_type(const std::string& t) {
  static const std::map<std::string, PType> k = {
      {"char", PType::I8},    {"int8", PType::I8},     {"uchar", PType::U8},  {"uint8", PType::U8},
      {"short", PType::I16},  {"int16", PType::I16},   {"ushort", PType::U16}, {"uint16", PType::U16},
      {"int", PType::I32},    {"int32", PType::I32},   {"uint", PType::U32},  {"uint32", PType::U32},
      {"float", PType::F32},  {"float32", PType::F32}, {"double", PType::F64}, {"float64", PType::F64}};
  auto it = k.find(t);
  return it == k.end() ? PType::Invalid : it->second;
}
size_t type_size(PType t) {
  switch (t) {
    case PType::I8: case PType::U8: return 1;
    case PType::I16: case PType::U16: return 2;
    case PType::I32: case PType::U32: case PType::F32: return 4;
    case PType::F64: return 8;
    default: return 0;
  }
}
double read_binary(const unsigned char* p, PType t) {
  switch (t) {
    case PType::I8: return static_cast<int8_t>(*p);
    case PType::U8: return *p;
    case PType::I16: { int16_t v; std::memcpy(&v, p, 2); return v; }
    case PType::U16: { uint16_t v; std::memcpy(&v, p, 2); return v; }
    case PType::I32: { int32_t v; std::memcpy(&v, p, 4); return v; }
    case PType::U32: { uint32_t v; std::memcpy(&v, p, 4); return v; }
    case PType::F32: { float v; std::memcpy(&v, p, 4); return v; }
    case PType::F64: { double v; std::memcpy(&v, p, 8); return v; }
    default: return 0;
  }
}

struct Property {
  std::string name;
  PType type = PType::Invalid;
  bool is_list = false;
  PType count_type = PType::Invalid;
};
struct Element {
  std::string name;
  uint64_t count = 0;
  std::vector<Property> props;
};

struct Mapping {
  void* p = nullptr;
  size_t n = 0;
  ~Mapping() {
    if (p) munmap(p, n);
  }
};

Status bad(const std::string& path, const std::string& what) {
  return Status(StatusCode::kInvalidArgument, path + ": " + what);
}

// Cursor over ASCII data: whitespace-separated numbers, lines ignored except for skipping.
struct AsciiCursor {
  const char* p;
  const char* end;
  void skip_space() {
    while (p < end && (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n')) ++p;
  }
  bool number(double* v) {
    skip_space();
    if (p >= end) return false;
    const char* s = p;
    while (p < end && !(*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n')) ++p;
    auto r = std::from_chars(s, p, *v);
    if (r.ec == std::errc() && r.ptr == p) return true;
    // from_chars rejects "nan"/"inf" spellings some writers use; treat them as parsed values so
    // the caller reports a non-finite coordinate rather than a syntax error.
    std::string tok(s, p);
    if (tok == "nan" || tok == "NaN" || tok == "-nan") { *v = NAN; return true; }
    if (tok == "inf" || tok == "Inf") { *v = INFINITY; return true; }
    if (tok == "-inf" || tok == "-Inf") { *v = -INFINITY; return true; }
    return false;
  }
  void skip_line() {
    const void* nl = std::memchr(p, '\n', static_cast<size_t>(end - p));
    p = nl ? static_cast<const char*>(nl) + 1 : end;
  }
};

}  // namespace

Status read_ply_nearest(const std::string& path, const double camera[3], size_t k, size_t d,
                        PlyNearest* out) {
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return Status(StatusCode::kIoError, path + ": cannot open: " + std::strerror(errno));
  struct stat sb;
  if (fstat(fd, &sb) != 0 || !S_ISREG(sb.st_mode)) {
    ::close(fd);
    return Status(StatusCode::kIoError, path + ": not a regular file");
  }
  Mapping m;
  m.n = static_cast<size_t>(sb.st_size);
  if (m.n == 0) {
    ::close(fd);
    return bad(path, "empty file, not a PLY point cloud");
  }
  m.p = mmap(nullptr, m.n, PROT_READ, MAP_PRIVATE, fd, 0);
  ::close(fd);
  if (m.p == MAP_FAILED) {
    m.p = nullptr;
    return Status(StatusCode::kIoError, path + ": mmap failed");
  }
  const char* base = static_cast<const char*>(m.p);
  const char* end = base + m.n;

  // ---- header ----
  const char* hdr_end_marker = nullptr;
  {
    const size_t limit = std::min<size_t>(m.n, 1 << 20);
    std::string_view sv(base, limit);
    size_t pos = sv.find("end_header");
    if (sv.substr(0, 3) != "ply" || pos == std::string_view::npos)
      return bad(path, "not a PLY file (missing 'ply' magic or 'end_header')");
    hdr_end_marker = base + pos;
  }
  const char* data = static_cast<const char*>(std::memchr(hdr_end_marker, '\n', static_cast<size_t>(end - hdr_end_marker)));
  if (!data) return bad(path, "header has no line end after end_header");
  ++data;
  std::istringstream header(std::string(base, hdr_end_marker));
  std::string line, format;
  std::vector<Element> elements;
  std::getline(header, line);  // "ply"
  while (std::getline(header, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string kw;
    ls >> kw;
    if (kw.empty() || kw == "comment" || kw == "obj_info") continue;
    if (kw == "format") {
      std::string ver;
      ls >> format >> ver;
      if (format != "ascii" && format != "binary_little_endian")
        return bad(path, "unsupported PLY format '" + format + "' (need ascii or binary_little_endian)");
    } else if (kw == "element") {
      Element e;
      long long count = -1;
      ls >> e.name >> count;
      if (e.name.empty() || count < 0 || ls.fail()) return bad(path, "malformed element line '" + line + "'");
      for (const Element& prev : elements)
        if (prev.name == e.name) return bad(path, "element '" + e.name + "' is declared twice");
      e.count = static_cast<uint64_t>(count);
      elements.push_back(e);
    } else if (kw == "property") {
      if (elements.empty()) return bad(path, "property before any element");
      Property p;
      std::string t;
      ls >> t;
      if (t == "list") {
        std::string ct, it;
        ls >> ct >> it >> p.name;
        p.is_list = true;
        p.count_type = parse_type(ct);
        p.type = parse_type(it);
        if (p.count_type == PType::Invalid || p.count_type == PType::F32 || p.count_type == PType::F64)
          return bad(path, "bad list count type in '" + line + "'");
      } else {
        p.type = parse_type(t);
        ls >> p.name;
      }
      if (p.type == PType::Invalid || p.name.empty()) return bad(path, "malformed property line '" + line + "'");
      elements.back().props.push_back(p);
    } else {
      return bad(path, "unknown header keyword '" + kw + "'");
    }
  }
  if (format.empty()) return bad(path, "header has no format line");
  // A record without properties occupies no bytes, so a huge count of them would be "read" forever
  // (fuzz_ply found one); PLY gives such an element no meaning, so it is refused.
  for (const Element& e : elements)
    if (e.props.empty() && e.count > 0) return bad(path, "element '" + e.name + "' has no properties");
  const bool ascii = format == "ascii";

  size_t vi = elements.size();
  for (size_t i = 0; i < elements.size(); ++i)
    if (elements[i].name == "vertex") vi = i;
  if (vi == elements.size()) return bad(path, "no 'vertex' element");
  const Element& V = elements[vi];
  std::map<std::string, size_t> col;
  for (size_t i = 0; i < V.props.size(); ++i) {
    if (V.props[i].is_list) return bad(path, "vertex property '" + V.props[i].name + "' is a list; expected scalars");
    col[V.props[i].name] = i;
  }
  for (const char* c : {"x", "y", "z"})
    if (!col.count(c)) return bad(path, std::string("vertex element has no '") + c + "' property");
  std::vector<size_t> fcol(d);
  for (size_t j = 0; j < d; ++j) {
    auto it = col.find("f" + std::to_string(j));
    if (it == col.end())
      return bad(path, "vertex element has no feature property 'f" + std::to_string(j) + "' (the model needs f0..f" +
                           std::to_string(d - 1) + ")");
    fcol[j] = it->second;
  }
  if (V.count < k)
    return bad(path, "cloud has " + std::to_string(V.count) + " points, the model needs N_near = " + std::to_string(k));
  if (V.count > 0xffffffffull) return bad(path, "more than 2^32 points");
  const size_t n = static_cast<size_t>(V.count);
  const size_t xyz_cols[3] = {col["x"], col["y"], col["z"]};
  // The count comes from the header: refuse one the file cannot hold before sizing buffers by it,
  // so memory stays proportional to the file. A binary record is the sum of its property sizes;
  // an ASCII one is bounded loosely by one byte, so that an ordinary truncation still gets the
  // scan's more specific "file ends inside" message.
  size_t min_record = 0;
  for (const auto& pr : V.props) min_record += type_size(pr.type);
  if (ascii) min_record = 1;
  if (min_record && n > static_cast<size_t>(end - data) / min_record)
    return bad(path, "header declares " + std::to_string(n) + " vertices, more than the " +
                         std::to_string(end - data) + " bytes after the header can hold (truncated?)");

  // Coordinates as double: exact for every PLY scalar type, so a double cloud's distances are
  // not those of its float rounding (spec §2 row 5: the smallest Euclidean distance).
  std::vector<double> xyz(3 * n);
  // Where each vertex's record starts, so the second pass decodes only the selected ones.
  std::vector<const char*> rec(n);
  std::vector<size_t> offs(V.props.size() + 1, 0);  // binary byte offsets within a vertex record
  for (size_t i = 0; i < V.props.size(); ++i) offs[i + 1] = offs[i] + type_size(V.props[i].type);
  const size_t vstride = offs.back();

  const char* p = data;
  // Skip (or, for the vertex element, scan) every element in file order.
  for (size_t e = 0; e < elements.size() && e <= vi; ++e) {
    const Element& E = elements[e];
    if (ascii) {
      AsciiCursor cur{p, end};
      for (uint64_t r = 0; r < E.count; ++r) {
        cur.skip_space();
        if (cur.p >= end) return bad(path, "file ends inside element '" + E.name + "' (record " + std::to_string(r) + ")");
        if (e == vi) {
          rec[r] = cur.p;
          double vals[3] = {0, 0, 0};
          const size_t need = std::max({xyz_cols[0], xyz_cols[1], xyz_cols[2]}) + 1;
          for (size_t c = 0; c < need; ++c) {
            double v;
            if (!cur.number(&v)) return bad(path, "vertex " + std::to_string(r) + ": malformed number");
            for (int a = 0; a < 3; ++a)
              if (xyz_cols[a] == c) vals[a] = v;
          }
          for (int a = 0; a < 3; ++a) {
            if (!std::isfinite(vals[a]) || std::fabs(vals[a]) > 3.0e38)
              return bad(path, "vertex " + std::to_string(r) + " has a non-finite coordinate");
            // The declared type's value, as the binary path reads it: ASCII "0.1" of a float
            // property is the float 0.1f, so ASCII and binary copies of a cloud select alike.
            const PType type = V.props[xyz_cols[a]].type;
            xyz[3 * r + a] = type == PType::F32 ? double(static_cast<float>(vals[a])) : vals[a];
          }
          cur.skip_line();
        } else {
          cur.skip_line();
        }
      }
      p = cur.p;
    } else {
      for (uint64_t r = 0; r < E.count; ++r) {
        if (e == vi) {
          if (static_cast<size_t>(end - p) < vstride)
            return bad(path, "file ends inside vertex " + std::to_string(r) + " (truncated?)");
          rec[r] = p;
          for (int a = 0; a < 3; ++a) {
            const size_t c = xyz_cols[a];
            double v = read_binary(reinterpret_cast<const unsigned char*>(p + offs[c]), V.props[c].type);
            if (!std::isfinite(v) || std::fabs(v) > 3.0e38)
              return bad(path, "vertex " + std::to_string(r) + " has a non-finite coordinate");
            xyz[3 * r + a] = v;
          }
          p += vstride;
          continue;
        }
        for (const Property& pr : E.props) {
          if (!pr.is_list) {
            if (static_cast<size_t>(end - p) < type_size(pr.type)) return bad(path, "file ends inside element '" + E.name + "'");
            p += type_size(pr.type);
            continue;
          }
          if (static_cast<size_t>(end - p) < type_size(pr.count_type)) return bad(path, "file ends inside element '" + E.name + "'");
          double cnt = read_binary(reinterpret_cast<const unsigned char*>(p), pr.count_type);
          p += type_size(pr.count_type);
          if (cnt < 0) return bad(path, "negative list length in element '" + E.name + "'");
          const uint64_t bytes = static_cast<uint64_t>(cnt) * type_size(pr.type);
          if (bytes > static_cast<uint64_t>(end - p)) return bad(path, "file ends inside element '" + E.name + "'");
          p += bytes;
        }
      }
    }
  }

  out->num_points = n;
  out->indices.assign(k, 0);
  kernels::select_nearest(xyz.data(), n, 3, camera, k, out->indices.data());
  out->features.assign(k * d, 0.0f);
  for (size_t i = 0; i < k; ++i) {
    const uint32_t r = out->indices[i];
    float* f = &out->features[i * d];
    if (ascii) {
      AsciiCursor cur{rec[r], end};
      std::vector<double> vals(V.props.size());
      for (size_t c = 0; c < V.props.size(); ++c)
        if (!cur.number(&vals[c])) return bad(path, "vertex " + std::to_string(r) + ": malformed number");
      for (size_t j = 0; j < d; ++j) f[j] = static_cast<float>(vals[fcol[j]]);
    } else {
      for (size_t j = 0; j < d; ++j)
        f[j] = static_cast<float>(read_binary(reinterpret_cast<const unsigned char*>(rec[r] + offs[fcol[j]]),
                                              V.props[fcol[j]].type));
    }
    for (size_t j = 0; j < d; ++j)
      if (!std::isfinite(f[j]))
        return bad(path, "vertex " + std::to_string(r) + " feature f" + std::to_string(j) + " is not finite");
  }
  return Status::Ok();
}

}  // namespace osmi::io
