#include "io/dataset.h"

#include <sys/stat.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

namespace osmi::io {
namespace {

using json = nlohmann::json;

// Every problem is reported through this, so the first one aborts the read with one line.
struct DatasetError {
  std::string message;
};

bool is_regular_file(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

std::string type_name(const json& v) { return v.type_name(); }

class SampleReader {
 public:
  SampleReader(const Dataset& ds, const json& obj, std::string where)
      : ds_(ds), obj_(obj), where_(std::move(where)) {}

  [[noreturn]] void fail(const std::string& key, const std::string& what) const {
    throw DatasetError{where_ + ": key '" + key + "': " + what};
  }
  // Null counts as absent, so a writer may emit every key and null the unused alternatives.
  const json* find(const std::string& key) const {
    auto it = obj_.find(key);
    return it == obj_.end() || it->is_null() ? nullptr : &*it;
  }
  std::string string(const std::string& key) const {
    const json* v = find(key);
    if (!v) throw DatasetError{where_ + ": missing key '" + key + "'"};
    return string_value(key, *v);
  }
  std::optional<std::string> opt_string(const std::string& key) const {
    const json* v = find(key);
    if (!v) return std::nullopt;
    return string_value(key, *v);
  }
  std::string path(const std::string& key) const { return resolve(key, string(key)); }
  std::optional<std::string> opt_path(const std::string& key) const {
    std::optional<std::string> p = opt_string(key);
    if (!p) return std::nullopt;
    return resolve(key, *p);
  }
  std::optional<std::array<double, 3>> opt_triple(const std::string& key) const {
    const json* v = find(key);
    if (!v) return std::nullopt;
    if (!v->is_array() || v->size() != 3) fail(key, "expected [x, y, z], got " + v->dump());
    std::array<double, 3> out{};
    for (size_t i = 0; i < 3; ++i) out[i] = finite((*v)[i], key);
    return out;
  }
  std::vector<double> polygon(const std::string& key) const {
    const json* v = find(key);
    if (!v) throw DatasetError{where_ + ": missing key '" + key + "'"};
    if (!v->is_array() || v->size() < 3)
      fail(key, "expected an array of at least 3 [x, y] pairs, got " + type_name(*v) +
                    (v->is_array() ? " of " + std::to_string(v->size()) : ""));
    std::vector<double> out;
    for (const json& p : *v) {
      if (!p.is_array() || p.size() != 2) fail(key, "vertex " + std::to_string(out.size() / 2) + " is not an [x, y] pair");
      out.push_back(finite(p[0], key));
      out.push_back(finite(p[1], key));
    }
    // Spec §11: rows with a negative coordinate are SeqTR's -1 padding, which PML drops.
    bool any_valid = false;
    for (size_t i = 0; i < out.size(); i += 2) any_valid |= out[i] >= 0 && out[i + 1] >= 0;
    if (!any_valid) fail(key, "no valid vertex (every row has a negative coordinate: -1 padding only)");
    return out;
  }

 private:
  std::string string_value(const std::string& key, const json& v) const {
    if (!v.is_string()) fail(key, "expected a string, got " + type_name(v));
    return v.get<std::string>();
  }
  std::string resolve(const std::string& key, const std::string& rel) const {
    if (rel.empty()) fail(key, "empty path");
    const std::string full = rel[0] == '/' ? rel : ds_.dir + "/" + rel;
    if (!is_regular_file(full)) fail(key, "file '" + full + "' not found");
    return full;
  }
  double finite(const json& x, const std::string& key) const {
    if (!x.is_number()) fail(key, "expected a number, got " + type_name(x));
    const double d = x.get<double>();
    if (!std::isfinite(d)) fail(key, "non-finite number");
    return d;
  }

  const Dataset& ds_;
  const json& obj_;
  std::string where_;
};

int positive_int(const json& top, const std::string& key, const std::string& where) {
  auto it = top.find(key);
  if (it == top.end()) throw DatasetError{where + ": missing key '" + key + "'"};
  if (!it->is_number_integer() || it->get<int64_t>() < 1 || it->get<int64_t>() > 65536)
    throw DatasetError{where + ": key '" + key + "': expected an integer 1..65536, got " + it->dump()};
  return static_cast<int>(it->get<int64_t>());
}

void read_top(const json& top, Dataset* ds) {
  const std::string& where = ds->json_path;
  if (!top.is_object()) throw DatasetError{where + ": top level must be a JSON object"};
  auto fmt = top.find("format");
  if (fmt == top.end()) throw DatasetError{where + ": missing key 'format'"};
  if (!fmt->is_string() || fmt->get<std::string>() != kDatasetFormat)
    throw DatasetError{where + ": format " + fmt->dump() + " is not supported (this osmi reads \"" +
                       kDatasetFormat + "\")"};
  ds->width = positive_int(top, "width", where);
  ds->height = positive_int(top, "height", where);
  ds->d_os = positive_int(top, "d_os", where);
  auto split = top.find("split");
  if (split != top.end() && !split->is_null()) {
    if (!split->is_string()) throw DatasetError{where + ": key 'split': expected a string, got " + type_name(*split)};
    ds->split = split->get<std::string>();
  }
  auto te = top.find("text_encoder");
  if (te != top.end() && !te->is_null()) {
    if (!te->is_string() || te->get<std::string>().empty())
      throw DatasetError{where + ": key 'text_encoder': expected a name or null, got " + te->dump()};
    ds->text_encoder = te->get<std::string>();
  }
  auto samples = top.find("samples");
  if (samples == top.end()) throw DatasetError{where + ": missing key 'samples'"};
  if (!samples->is_array() || samples->empty())
    throw DatasetError{where + ": key 'samples': expected a non-empty array, got " + type_name(*samples) +
                       (samples->is_array() ? " of 0" : "")};
  std::set<std::string> ids;
  for (size_t i = 0; i < samples->size(); ++i) {
    const json& s = (*samples)[i];
    const std::string index = where + ": sample #" + std::to_string(i);
    if (!s.is_object()) throw DatasetError{index + " is " + type_name(s) + ", expected an object"};
    DatasetSample out;
    out.id = SampleReader(*ds, s, index).string("id");
    if (out.id.empty()) throw DatasetError{index + ": key 'id': empty"};
    if (!ids.insert(out.id).second) throw DatasetError{index + ": key 'id': '" + out.id + "' appears twice"};
    const SampleReader r(*ds, s, where + ": sample '" + out.id + "'");
    out.image = r.path("image");
    out.gt_mask = r.path("gt_mask");
    out.gt_polygon = r.polygon("gt_polygon");
    out.seg = r.opt_path("seg");
    out.instruction = r.opt_string("instruction");
    out.h_llp = r.opt_path("h_llp");
    out.description = r.opt_string("description");
    out.h_vci = r.opt_path("h_vci");
    out.points = r.opt_path("points");
    out.camera = r.opt_triple("camera");
    out.ova_feats = r.opt_path("ova_feats");
    ds->samples.push_back(std::move(out));
  }
}

}  // namespace

Status read_dataset(const std::string& dir, Dataset* out) {
  Dataset ds;
  ds.dir = dir;
  while (ds.dir.size() > 1 && ds.dir.back() == '/') ds.dir.pop_back();
  ds.json_path = ds.dir + "/dataset.json";
  std::ifstream in(ds.json_path, std::ios::binary);
  if (!in || !is_regular_file(ds.json_path))
    return Status(StatusCode::kIoError, dir + ": no dataset.json (cannot open '" + ds.json_path + "')");
  std::stringstream text;
  text << in.rdbuf();
  json top;
  try {
    top = json::parse(text.str());
  } catch (const json::parse_error& e) {
    return Status(StatusCode::kInvalidArgument,
                  ds.json_path + ": not valid JSON (parse error at byte " + std::to_string(e.byte) + ")");
  }
  try {
    read_top(top, &ds);
  } catch (const DatasetError& e) {
    return Status(StatusCode::kInvalidArgument, e.message);
  } catch (const json::exception& e) {  // not expected after the type checks; still one line
    return Status(StatusCode::kInvalidArgument, ds.json_path + ": " + e.what());
  }
  *out = std::move(ds);
  return Status::Ok();
}

}  // namespace osmi::io
