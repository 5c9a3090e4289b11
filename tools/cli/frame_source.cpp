#include "cli/frame_source.h"

#include <cmath>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

#include "cli/args.h"
#include "io/image_io.h"
#include "io/npy.h"
#include "io/ply.h"
#include "io/seg_provider.h"

namespace osmi::cli {
namespace {

std::string dims(int64_t d) { return "[" + std::to_string(d) + "]"; }

// A [d] or [1,d] vector (llp/vci) or an [rows, cols] matrix (ova), checked against the model.
std::vector<float> load_features(const std::string& flag, const std::string& path, int64_t rows,
                                 int64_t cols) {
  io::NpyArray a;
  Status s = io::read_npy(path, &a);
  if (!s.ok()) throw ArgError(flag + " " + s.message());
  bool ok;
  if (rows == 1)
    ok = (a.shape.size() == 1 && a.shape[0] == cols) ||
         (a.shape.size() == 2 && a.shape[0] == 1 && a.shape[1] == cols);
  else
    ok = a.shape.size() == 2 && a.shape[0] == rows && a.shape[1] == cols;
  if (!ok) {
    std::string got = "[";
    for (size_t i = 0; i < a.shape.size(); ++i) got += (i ? "," : "") + std::to_string(a.shape[i]);
    got += "]";
    const std::string want = rows == 1 ? "[" + std::to_string(cols) + "] or [1," + std::to_string(cols) + "]"
                                       : "[" + std::to_string(rows) + "," + std::to_string(cols) + "]";
    throw ArgError(flag + " " + path + ": shape " + got + " does not match the model's " + want);
  }
  std::vector<float> v(a.data.size());
  for (size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(a.data[i]) || std::fabs(a.data[i]) > 3.0e38)
      throw ArgError(flag + " " + path + ": non-finite value at index " + std::to_string(i));
    v[i] = static_cast<float>(a.data[i]);
  }
  return v;
}

// One language input (instruction -> h_llp or description -> h_vci): vector xor text, and a text
// only with a text encoder, and one that has words.
void check_language(const std::optional<std::string>& vec, const std::optional<std::string>& text,
                    const std::string& vec_name, const std::string& text_name, const char* what,
                    int d, const Model& model, const SourceNames& n) {
  const std::string& p = n.prefix;
  if (vec && text) throw ArgError(p + "give " + vec_name + " or " + text_name + ", not both");
  if (text) {
    if (model.text_encoder().empty())
      throw ArgError(p + text_name + ": this model has no text encoder; pass the " + what +
                     "'s embedding as " + vec_name + " H.npy (" + dims(d) + " float32)");
    std::vector<float> probe(static_cast<size_t>(d));
    const std::unique_ptr<TextEmbedder> e = make_text_embedder(model.text_encoder(), d);
    Status s = e->embed(*text, probe.data());
    if (!s.ok()) throw ArgError(p + text_name + ": " + s.message() + " ('" + *text + "')");
    return;
  }
  if (!vec)
    throw ArgError(p + (model.text_encoder().empty()
                            ? vec_name + " H.npy is required (" + what + " embedding, " + dims(d) + ")"
                            : vec_name + " H.npy or " + text_name + " TEXT is required (" + what + ", " +
                                  dims(d) + ")"));
}

}  // namespace

SourceNames run_flag_names() {
  SourceNames n;
  n.image = "--image";
  n.seg = "--seg";
  n.llp = "--llp";
  n.instruction = "--instruction";
  n.vci = "--vci";
  n.description = "--description";
  n.ova = "--ova";
  n.points = "--points";
  n.camera = "--camera";
  n.refuse_unused = true;
  return n;
}

std::unique_ptr<TextEmbedder> make_text_embedder(std::string_view text_encoder, int dim) {
  if (text_encoder == "osmi-hash-v1") return std::make_unique<HashTextEmbedder>(dim);
  if (text_encoder.empty()) return nullptr;
  // Model::load refuses unknown names, so this is a runtime/CLI mismatch, not bad input.
  throw std::runtime_error("no text embedder for '" + std::string(text_encoder) + "' in this build");
}

void check_frame_source(const FrameSource& src, const Model& model, const SourceNames& n) {
  const ModelInputs m = model_inputs(model);
  const std::string& p = n.prefix;
  if (src.ova && src.points) throw ArgError(p + "give " + n.ova + " or " + n.points + ", not both");
  check_language(src.llp, src.instruction, n.llp, n.instruction, "instruction", m.d_llp, model, n);
  if (m.use_vci) {
    check_language(src.vci, src.description, n.vci, n.description, "description", m.d_vci, model, n);
  } else if (n.refuse_unused && (src.vci || src.description)) {
    throw ArgError(p + "this model was built with use_vci=false and takes no " + n.vci + "/" + n.description);
  }
  if (m.use_ova) {
    if (src.points.has_value() != src.camera.has_value())
      throw ArgError(p + n.points + " and " + n.camera + " go together");
    if (!src.ova && !src.points)
      throw ArgError(p + "this model needs OVA features: " + n.ova + " FEATS.npy ([" + std::to_string(m.n_near) +
                     "," + std::to_string(m.d_os) + "]) or " + n.points + " CLOUD.ply " + n.camera + " X,Y,Z");
  } else if (n.refuse_unused && (src.ova || src.points)) {
    throw ArgError(p + "this model was built with use_ova=false and takes no " + n.ova + "/" + n.points);
  }
  if (!m.use_seg && n.refuse_unused && src.seg)
    throw ArgError(p + "this model was built with use_seg=false and takes no " + n.seg);
}

namespace {

void load_frame_unprefixed(const FrameSource& src, const Model& model, const SourceNames& n,
                           const TextEmbedder* vci_embedder, LoadedFrame* f) {
  const ModelInputs m = model_inputs(model);
  f->image = io::read_rgb_image(n.image, src.image);
  if (m.use_seg) {
    if (src.seg) {
      f->seg = io::read_rgb_image(n.seg, *src.seg);
      f->seg_provider = "file";
    } else {
      // The built-in graph segmentation stands in for SAM (seg_provider.h), run on the frame at
      // the model's input size so segment scales match what the model saw in training.
      cv::Mat small;
      cv::resize(f->image, small, cv::Size(m.width, m.height), 0, 0, cv::INTER_AREA);
      f->seg = io::builtin_segmentation(small);
      f->seg_provider = "builtin_graph_segmentation";
    }
  }
  if (src.llp) {
    f->llp = load_features(n.llp, *src.llp, 1, m.d_llp);
    f->llp_provider = "npy";
  } else {
    f->instruction = *src.instruction;
    f->llp_provider = "text";
  }
  if (m.use_vci) {
    if (src.vci) {
      f->vci = load_features(n.vci, *src.vci, 1, m.d_vci);
      f->vci_provider = "npy";
    } else if (m.d_vci != m.d_llp) {
      // The Pipeline's one embedder has width d_llp; this description needs d_vci.
      if (!vci_embedder || vci_embedder->dim() != m.d_vci)
        throw std::runtime_error("internal: no " + std::to_string(m.d_vci) + "-d text embedder for the description");
      f->vci.resize(static_cast<size_t>(m.d_vci));
      Status s = vci_embedder->embed(*src.description, f->vci.data());
      if (!s.ok()) throw ArgError(n.description + ": " + s.message());
      f->vci_provider = "text";
    } else {
      f->description = *src.description;
      f->vci_provider = "text";
    }
  }
  if (m.use_ova && src.ova) {
    f->ova = load_features(n.ova, *src.ova, m.n_near, m.d_os);
    f->ova_provider = "npy";
  } else if (m.use_ova) {
    // The PLY reader selects the nearest points itself so that only their features are decoded.
    io::PlyNearest near;
    Status ps = io::read_ply_nearest(*src.points, src.camera->data(), static_cast<size_t>(m.n_near),
                                     static_cast<size_t>(m.d_os), &near);
    if (!ps.ok()) throw ArgError(n.points + " " + ps.message());
    f->ova = std::move(near.features);
    f->cloud_points = near.num_points;
    f->ova_provider = "ply_nearest";
  }
}

ImageView view_of(const cv::Mat& m) {
  ImageView v;
  v.data = m.data;
  v.width = m.cols;
  v.height = m.rows;
  v.channels = 3;
  v.stride = m.step[0];
  return v;
}

}  // namespace

void load_frame(const FrameSource& src, const Model& model, const SourceNames& names,
                const TextEmbedder* vci_embedder, LoadedFrame* out) {
  *out = LoadedFrame();
  try {
    load_frame_unprefixed(src, model, names, vci_embedder, out);
  } catch (const std::exception& e) {
    if (names.prefix.empty()) throw;
    throw ArgError(names.prefix + e.what());
  }
}

FrameInputs LoadedFrame::inputs() {
  FrameInputs in;
  image_view = view_of(image);
  in.image = image_view;
  if (!seg.empty()) {
    seg_view = view_of(seg);
    in.seg = &seg_view;
  }
  if (!llp.empty()) in.h_llp = llp.data();
  else in.instruction = instruction;
  if (!vci.empty()) in.h_vci = vci.data();
  else in.description = description;
  if (!ova.empty()) in.ova_feats = ova.data();
  return in;
}

}  // namespace osmi::cli
