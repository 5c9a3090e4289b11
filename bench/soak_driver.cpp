// Soak driver (issue 8 item 5, bench/soak.sh): one Pipeline over one loaded model runs N whole
// frames (preprocess + inference + polygon + mask; the point-cloud path selects the N_near
// nearest points each frame), cycling through four different input frames. Reports the
// resident set size (/proc/self/statm, not the peak) after the first frame, every `--every`
// frames and at the end, and the latency drift: median and p99 of the first and the last 1000
// frames. Prints one JSON object.
// Usage: soak_driver MODEL.osmi [--iters N=10000] [--threads T=1] [--every K=1000]
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "osmi/pipeline.h"
#include "../tools/stats/percentile.h"

namespace {

long rss_bytes() {
  std::ifstream f("/proc/self/statm");
  long size = 0, resident = 0;
  f >> size >> resident;
  return resident * sysconf(_SC_PAGESIZE);
}

long minor_faults() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_minflt;
}

const auto quantile = osmi::stats::percentile;

std::string loadavg() {
  std::ifstream f("/proc/loadavg");
  std::string a, b, c;
  f >> a >> b >> c;
  return a + " " + b + " " + c;
}

// One camera frame, SAM frame, vectors and point cloud of the model's shapes.
struct Frame {
  std::vector<uint8_t> rgb, seg;
  std::vector<float> llp, vci, xyz, feats;
};

Frame make_frame(const osmi::ModelInputs& mi, unsigned seed, size_t points) {
  std::mt19937 gen(seed);
  std::uniform_int_distribution<int> byte(0, 255), label(0, 7);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  Frame f;
  f.rgb.resize(size_t(mi.width) * mi.height * 3);
  for (auto& b : f.rgb) b = static_cast<uint8_t>(byte(gen));
  f.seg.resize(f.rgb.size());
  for (size_t i = 0; i < f.seg.size(); i += 3) f.seg[i] = f.seg[i + 1] = f.seg[i + 2] = static_cast<uint8_t>(32 * label(gen));
  f.llp.resize(mi.d_llp);
  f.vci.resize(mi.d_vci);
  for (auto& x : f.llp) x = normal(gen);
  for (auto& x : f.vci) x = normal(gen);
  f.xyz.resize(3 * points);
  f.feats.resize(points * mi.d_os);
  for (auto& x : f.xyz) x = normal(gen);
  for (auto& x : f.feats) x = normal(gen);
  return f;
}

int fail(const char* what, const std::string& msg) {
  std::fprintf(stderr, "soak_driver: %s: %s\n", what, msg.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) return fail("usage", "soak_driver MODEL.osmi [--iters N] [--threads T] [--every K]");
  long iters = 10000, every = 1000;
  int threads = 1;
  for (int i = 2; i + 1 < argc; i += 2) {
    const std::string f = argv[i];
    const long v = std::strtol(argv[i + 1], nullptr, 10);
    if (f == "--iters" && v >= 2000) iters = v;
    else if (f == "--threads" && v >= 1 && v <= 256) threads = static_cast<int>(v);
    else if (f == "--every" && v >= 1) every = v;
    else return fail(argv[i], std::string("bad flag or value '") + argv[i + 1] + "' (--iters needs >= 2000)");
  }
  if (argc % 2) return fail(argv[argc - 1], "missing value");

  std::unique_ptr<osmi::Model> model;
  osmi::Status st = osmi::Model::load(argv[1], {}, &model);
  if (!st.ok()) return fail("load", st.message());
  const osmi::ModelInputs mi = osmi::model_inputs(*model);
  osmi::PipelineOptions po;
  po.session.threads = threads;
  std::unique_ptr<osmi::Pipeline> pipe;
  if (!(st = osmi::Pipeline::create(*model, po, &pipe)).ok()) return fail("create", st.message());

  constexpr size_t kPoints = 4096;
  std::vector<Frame> frames;
  for (unsigned k = 0; k < 4; ++k) frames.push_back(make_frame(mi, 100 + k, kPoints));
  std::vector<osmi::FrameInputs> inputs(frames.size());
  std::vector<osmi::ImageView> segs(frames.size());
  std::vector<osmi::PointCloudView> clouds(frames.size());
  for (size_t k = 0; k < frames.size(); ++k) {
    Frame& f = frames[k];
    osmi::FrameInputs& in = inputs[k];
    in.image = {f.rgb.data(), mi.width, mi.height, 3, 0};
    segs[k] = {f.seg.data(), mi.width, mi.height, 3, 0};
    if (mi.use_seg) in.seg = &segs[k];
    in.h_llp = f.llp.data();
    if (mi.use_vci) in.h_vci = f.vci.data();
    clouds[k] = {f.xyz.data(), kPoints, 3, f.feats.data(), 0};
    if (mi.use_ova) in.cloud = &clouds[k];
    in.camera[0] = 0.1 * k;
  }

  // Everything the loop records is allocated before it.
  std::vector<double> ms(static_cast<size_t>(iters));
  std::vector<long> rss_at, rss_iter;
  rss_at.reserve(iters / every + 2);
  rss_iter.reserve(iters / every + 2);
  osmi::FrameResult r;
  if (!(st = pipe->run(inputs[0], &r)).ok()) return fail("first frame", st.message());
  const std::string load0 = loadavg();
  const long faults0 = minor_faults();
  rss_at.push_back(rss_bytes());
  rss_iter.push_back(0);
  using Clock = std::chrono::steady_clock;
  const auto t_start = Clock::now();
  for (long i = 0; i < iters; ++i) {
    const auto a = Clock::now();
    st = pipe->run(inputs[static_cast<size_t>(i) % inputs.size()], &r);
    const auto b = Clock::now();
    if (!st.ok()) return fail("frame", st.message());
    ms[static_cast<size_t>(i)] = std::chrono::duration<double, std::milli>(b - a).count();
    if ((i + 1) % every == 0) {
      rss_at.push_back(rss_bytes());
      rss_iter.push_back(i + 1);
    }
  }
  const double wall_s = std::chrono::duration<double>(Clock::now() - t_start).count();
  const long faults = minor_faults() - faults0;
  const std::string load1 = loadavg();

  const size_t w = 1000;
  const std::vector<double> first(ms.begin(), ms.begin() + w), last(ms.end() - w, ms.end());
  const double med_first = quantile(first, 0.5), med_last = quantile(last, 0.5);
  std::printf("{\"model\": \"%s\", \"iters\": %ld, \"threads\": %d, \"cloud_points\": %zu, \"wall_s\": %.2f,\n", argv[1],
              iters, threads, kPoints, wall_s);
  std::printf(" \"loadavg_start\": \"%s\", \"loadavg_end\": \"%s\",\n", load0.c_str(), load1.c_str());
  std::printf(" \"rss_start_bytes\": %ld, \"rss_end_bytes\": %ld, \"rss_delta_bytes\": %ld, \"steady_minor_faults\": %ld,\n",
              rss_at.front(), rss_at.back(), rss_at.back() - rss_at.front(), faults);
  std::printf(" \"rss_bytes\": [");
  for (size_t k = 0; k < rss_at.size(); ++k) std::printf("%s[%ld, %ld]", k ? ", " : "", rss_iter[k], rss_at[k]);
  std::printf("],\n \"first_1000_ms\": {\"p50\": %.4f, \"p99\": %.4f}, \"last_1000_ms\": {\"p50\": %.4f, \"p99\": %.4f},\n",
              med_first, quantile(first, 0.99), med_last, quantile(last, 0.99));
  std::printf(" \"all_ms\": {\"min\": %.4f, \"p50\": %.4f, \"p99\": %.4f, \"max\": %.4f},\n", quantile(ms, 0), quantile(ms, 0.5),
              quantile(ms, 0.99), quantile(ms, 1));
  std::printf(" \"median_drift_percent\": %.2f}\n", med_first > 0 ? 100.0 * (med_last - med_first) / med_first : 0.0);
  return 0;
}
