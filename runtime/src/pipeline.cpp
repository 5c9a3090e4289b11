#include "osmi/pipeline.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <new>
#include <string>
#include <vector>

#include "osmi/kernels/image_resize.h"
#include "osmi/kernels/reference.h"
#include "osmi/kernels/select_nearest.h"
#include "model_checks.h"
#include "osmi/osmi_model_generated.h"

namespace osmi {
namespace {

using Clock = std::chrono::steady_clock;
double ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}
Status invalid(std::string m) { return Status(StatusCode::kInvalidArgument, std::move(m)); }

}  // namespace

struct Pipeline::Impl {
  const Model* model = nullptr;
  PipelineOptions opt;
  std::unique_ptr<Session> session;
  int H = 0, W = 0, n_near = 0, d_os = 0, d_llp = 0, d_vci = 0;
  bool use_seg = false, use_vci = false, use_ova = false;
  float pixel_scale = 1;
  // Buffers sized once at create().
  std::vector<float> resize_tmp;
  std::vector<uint8_t> mask;
  std::vector<double> vertices_px, raster_scratch;
  std::vector<uint32_t> nearest;
  std::vector<float> vertices_norm;
  std::atomic<bool> running{false};  // a run() is in progress (run refuses a second meanwhile)

  Status check_image(const char* what, const ImageView& v) const {
    if (!v.data) return invalid(std::string(what) + ": no pixel data");
    if (v.channels != 3 && v.channels != 4)
      return invalid(std::string(what) + ": expected 3 or 4 channels, got " + std::to_string(v.channels));
    if (v.width < 1 || v.height < 1)
      return invalid(std::string(what) + ": empty image " + std::to_string(v.width) + "x" + std::to_string(v.height));
    if (v.width > opt.max_image_width || v.height > opt.max_image_height)
      return invalid(std::string(what) + ": " + std::to_string(v.width) + "x" + std::to_string(v.height) +
                     " exceeds the pipeline's maximum " + std::to_string(opt.max_image_width) + "x" +
                     std::to_string(opt.max_image_height) + " (PipelineOptions::max_image_*)");
    if (v.stride && v.stride < size_t(v.width) * v.channels) return invalid(std::string(what) + ": stride smaller than a row");
    return Status::Ok();
  }
  Status image_input(const char* name, const ImageView& v) {
    size_t n = 0;
    float* dst = session->input_data(name, &n);
    if (!dst || n != size_t(3) * H * W) return Status(StatusCode::kInternal, std::string("model has no input ") + name);
    kernels::image_to_planar(v.data, v.width, v.height, v.channels, v.stride ? v.stride : size_t(v.width) * v.channels,
                             W, H, pixel_scale, dst, resize_tmp.data());
    return Status::Ok();
  }
  Status vector_input(const char* name, const float* vec, std::string_view text, const char* text_flag, int d) {
    size_t n = 0;
    float* dst = session->input_data(name, &n);
    if (!dst || n != size_t(d)) return Status(StatusCode::kInternal, std::string("model has no input ") + name);
    if (vec && !text.empty())
      return invalid(std::string(name) + ": give the vector or the " + text_flag + ", not both");
    if (vec) return session->set_input(name, vec, n);  // also rejects NaN/Inf, naming the input
    if (text.empty()) return invalid(std::string(name) + ": give a [" + std::to_string(d) + "] vector or the " + text_flag);
    if (!opt.text_embedder)
      return invalid(std::string(text_flag) + ": this pipeline has no text embedder; pass the " + name + " vector");
    if (opt.text_embedder->dim() != d)
      return invalid(std::string(text_flag) + ": text embedder '" + opt.text_embedder->name() + "' gives " +
                     std::to_string(opt.text_embedder->dim()) + "-d vectors, the model's " + name + " is " + std::to_string(d));
    Status st = opt.text_embedder->embed(text, dst);
    if (!st.ok()) return st;
    for (int i = 0; i < d; ++i)  // a caller's embedder is not trusted more than a caller's vector
      if (!std::isfinite(dst[i]))
        return invalid(std::string(text_flag) + ": text embedder '" + opt.text_embedder->name() +
                       "' produced a non-finite value at " + std::to_string(i));
    return Status::Ok();
  }
};

ModelInputs model_inputs(const Model& model) {
  ModelInputs m;
  const fb::ModelConfig* c = model.graph().config();
  if (!c) return m;
  m.width = c->width();
  m.height = c->height();
  m.d_llp = c->d_llp();
  m.d_vci = c->d_vci();
  m.d_os = c->d_os();
  m.n_near = c->n_near();
  m.n_vertices = c->n_q();
  m.use_seg = c->use_seg();
  m.use_vci = c->use_vci();
  m.use_ova = c->use_ova();
  m.pixel_scale = c->pixel_scale();
  return m;
}

Pipeline::Pipeline() : impl_(std::make_unique<Impl>()) {}
Pipeline::~Pipeline() = default;
const Session& Pipeline::session() const { return *impl_->session; }

// Function-try-block: an allocation failure in the pipeline's buffers becomes a Status (the
// Session inside reports its own).
Status Pipeline::create(const Model& model, const PipelineOptions& options, std::unique_ptr<Pipeline>* out) try {
  if (!out) return invalid("Pipeline::create: out is null");
  std::unique_ptr<Pipeline> p(new Pipeline());
  Impl& m = *p->impl_;
  m.model = &model;
  m.opt = options;
  const fb::ModelConfig* c = model.graph().config();
  if (!c) return Status(StatusCode::kInvalidModel, "model has no config");
  m.H = c->height();
  m.W = c->width();
  m.n_near = c->n_near();
  m.d_os = c->d_os();
  m.d_llp = c->d_llp();
  m.d_vci = c->d_vci();
  m.use_seg = c->use_seg();
  m.use_vci = c->use_vci();
  m.use_ova = c->use_ova();
  m.pixel_scale = static_cast<float>(c->pixel_scale());
  if (m.opt.max_image_width < 0 || m.opt.max_image_height < 0)
    return invalid("max image size " + std::to_string(m.opt.max_image_width) + "x" +
                   std::to_string(m.opt.max_image_height) + " is negative (0 means the model's W x H)");
  if (m.opt.max_image_width == 0) m.opt.max_image_width = m.W;
  if (m.opt.max_image_height == 0) m.opt.max_image_height = m.H;
  if (m.opt.max_image_width > 32768 || m.opt.max_image_height > 32768)
    return invalid("max image size " + std::to_string(m.opt.max_image_width) + "x" + std::to_string(m.opt.max_image_height) +
                   " is larger than 32768x32768");
  if (m.opt.budget_ms < 0 || !std::isfinite(m.opt.budget_ms)) return invalid("budget_ms must be a finite number >= 0");
  // The embedder must be the one the model was trained with: a built-in one (osmi-hash-v1) on a
  // model that records another encoder or none (it was trained on ada-002 vectors, say) would give
  // vectors from a different space, silently. A caller's own embedder (its name not a built-in)
  // is accepted for a model that records none: that is how a robot plugs in its ada-002 client.
  if (m.opt.text_embedder) {
    const std::string_view mine = m.opt.text_embedder->name(), theirs = model.text_encoder();
    if (theirs.empty() ? is_known_text_encoder(mine) : mine != theirs)
      return invalid("text_embedder '" + std::string(mine) + "' does not match the model's text encoder " +
                     (theirs.empty() ? std::string("(none: the model takes h_llp/h_vci vectors)")
                                     : "'" + std::string(theirs) + "'"));
  }
  Status st = Session::create(model, options.session, &m.session);
  if (!st.ok()) return st;
  size_t n = 0;
  const float* y = m.session->output_data("vertices", &n);
  if (!y || n % 2 || n == 0) return Status(StatusCode::kInvalidModel, "model has no [N,2] output named 'vertices'");
  const int nv = static_cast<int>(n / 2);
  m.resize_tmp.resize(kernels::image_resize_scratch_floats(m.opt.max_image_height, m.W));
  m.vertices_px.resize(n);
  m.vertices_norm.resize(n);
  m.raster_scratch.resize(nv);
  m.nearest.resize(m.n_near);
  if (m.opt.want_mask) m.mask.resize(size_t(m.opt.max_image_width) * m.opt.max_image_height);
  *out = std::move(p);
  return Status::Ok();
} catch (const std::bad_alloc&) {
  return detail::out_of_memory("creating a pipeline", {}, 0);
} catch (const std::exception& e) {  // e.g. std::length_error: no exception leaves the API
  return Status(StatusCode::kInternal, std::string("creating a pipeline: ") + e.what());
}

Status Pipeline::run(const FrameInputs& in, FrameResult* r) {
  Impl& m = *impl_;
  if (!r) return invalid("Pipeline::run: result is null");
  // One run at a time (pipeline.h): the buffers and the Session are this Pipeline's own.
  if (m.running.exchange(true, std::memory_order_acquire))
    return invalid("Pipeline::run called while another run of this Pipeline is in progress (one Pipeline per thread)");
  struct Release {
    std::atomic<bool>& flag;
    ~Release() { flag.store(false, std::memory_order_release); }
  } release{m.running};
  const auto t0 = Clock::now();
  Status st = m.check_image("image", in.image);
  if (!st.ok()) return st;
  if (m.use_seg) {
    if (!in.seg) return invalid("seg: this model needs the segmentation (SAM label) image");
    if ((st = m.check_image("seg", *in.seg), !st.ok())) return st;
  }
  if ((st = m.image_input("img", in.image), !st.ok())) return st;
  if (m.use_seg && (st = m.image_input("seg", *in.seg), !st.ok())) return st;
  if ((st = m.vector_input("h_llp", in.h_llp, in.instruction, "instruction", m.d_llp), !st.ok())) return st;
  if (m.use_vci && (st = m.vector_input("h_vci", in.h_vci, in.description, "description", m.d_vci), !st.ok()))
    return st;
  r->cloud_points = 0;
  if (m.use_ova) {
    if (in.ova_feats) {
      st = m.session->set_input("ova_feats", in.ova_feats, size_t(m.n_near) * m.d_os);
      if (!st.ok()) return st;
    } else if (in.cloud) {
      const PointCloudView& c = *in.cloud;
      if (!c.xyz || !c.features) return invalid("cloud: xyz and features are required");
      if (c.count < size_t(m.n_near))
        return invalid("cloud has " + std::to_string(c.count) + " points, the model needs N_near = " + std::to_string(m.n_near));
      if (c.xyz_stride < 3) return invalid("cloud: xyz_stride must be >= 3");
      if (c.feature_stride && c.feature_stride < size_t(m.d_os))
        return invalid("cloud: feature_stride " + std::to_string(c.feature_stride) + " is less than d_os = " +
                       std::to_string(m.d_os) + " (0 means d_os)");
      for (int a = 0; a < 3; ++a)
        if (!std::isfinite(in.camera[a])) return invalid("camera: position must be three finite numbers");
      for (size_t i = 0; i < c.count; ++i)
        for (int a = 0; a < 3; ++a)
          if (!std::isfinite(c.xyz[i * c.xyz_stride + a]))
            return invalid("cloud: point " + std::to_string(i) + " has a non-finite coordinate");
      kernels::select_nearest(c.xyz, c.count, c.xyz_stride, in.camera, m.n_near, m.nearest.data());
      size_t n = 0;
      float* dst = m.session->input_data("ova_feats", &n);
      const size_t fs = c.feature_stride ? c.feature_stride : size_t(m.d_os);
      for (int i = 0; i < m.n_near; ++i)
        for (int j = 0; j < m.d_os; ++j) {
          const float v = c.features[size_t(m.nearest[i]) * fs + j];
          if (!std::isfinite(v))
            return invalid("cloud: point " + std::to_string(m.nearest[i]) + " feature " + std::to_string(j) + " is not finite");
          dst[size_t(i) * m.d_os + j] = v;
        }
      r->cloud_points = c.count;
    } else {
      return invalid("ova_feats: this model needs [" + std::to_string(m.n_near) + "," + std::to_string(m.d_os) +
                     "] OVA features or a point cloud");
    }
  }
  const auto t1 = Clock::now();
  // A Session deadline miss (SessionOptions::deadline_is_error) still wrote the outputs
  // (session.h): finish the frame and return that status with the result filled in.
  const Status session_st = m.session->run(&r->inference);
  if (!session_st.ok() && session_st.code() != StatusCode::kDeadlineExceeded) return session_st;
  const auto t2 = Clock::now();

  size_t n = 0;
  const float* y = m.session->output_data("vertices", &n);
  const int nv = static_cast<int>(n / 2);
  const int ow = in.image.width, oh = in.image.height;
  for (size_t i = 0; i < n; ++i)
    if (!std::isfinite(y[i]))  // e.g. finite but extreme inputs (3e38) overflowing inside the network
      return Status(StatusCode::kInternal, "the network produced a non-finite vertex (inputs out of any trained range?)");
  for (size_t i = 0; i < n; ++i) m.vertices_norm[i] = y[i];
  // §10.1: x = u * W_in, then / s_x with s_x = W_in / W_orig, i.e. x = u * W_orig.
  for (int i = 0; i < nv; ++i) {
    m.vertices_px[2 * i] = double(y[2 * i]) * m.W * (double(ow) / m.W);
    m.vertices_px[2 * i + 1] = double(y[2 * i + 1]) * m.H * (double(oh) / m.H);
  }
  if (m.opt.want_mask)
    kernels::rasterize_polygon_evenodd(nv, m.vertices_px.data(), oh, ow, m.mask.data(), m.raster_scratch.data());
  const auto t3 = Clock::now();

  r->num_vertices = nv;
  r->vertices_normalized = m.vertices_norm.data();
  r->vertices_px = m.vertices_px.data();
  r->mask = m.opt.want_mask ? m.mask.data() : nullptr;
  r->width = ow;
  r->height = oh;
  r->preprocess_ms = ms(t0, t1);
  r->postprocess_ms = ms(t2, t3);
  r->total_ms = ms(t0, t3);
  // Both budgets count: the frame's (PipelineOptions) and the inference's (SessionOptions).
  r->deadline_met = (m.opt.budget_ms <= 0 || r->total_ms <= m.opt.budget_ms) && r->inference.deadline_met;
  if (!session_st.ok()) return session_st;
  if (!r->deadline_met && m.opt.deadline_is_error)
    return Status(StatusCode::kDeadlineExceeded, "frame took " + std::to_string(r->total_ms) + " ms, budget " +
                                                     std::to_string(m.opt.budget_ms) + " ms");
  return Status::Ok();
}

}  // namespace osmi
