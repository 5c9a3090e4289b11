// A robot process using osmi as a library: load once, then per camera frame hand over memory and
// get the target's polygon and mask. No files, no allocation per frame.
// Build: in the tree (target osmi_example_robot_loop), or outside it against an installed osmi
// (find_package(osmi), target osmi::runtime: tests/install). Run: osmi_example_robot_loop M.osmi
#include <cstdio>
#include <vector>

#include "osmi/pipeline.h"

int main(int argc, char** argv) {
  if (argc != 2) return std::fprintf(stderr, "usage: %s MODEL.osmi\n", argv[0]), 2;
  std::unique_ptr<osmi::Model> model;
  osmi::Status s = osmi::Model::load(argv[1], {}, &model);  // mmap + full verification
  if (!s.ok()) return std::fprintf(stderr, "%s\n", s.message().c_str()), 1;
  const osmi::ModelInputs mi = osmi::model_inputs(*model);

  osmi::HashTextEmbedder text(mi.d_llp);
  osmi::PipelineOptions opt;
  opt.max_image_width = 640, opt.max_image_height = 480;  // largest camera frame we will pass
  opt.budget_ms = 100;                                       // 10 Hz deadline
  // Texts only through the encoder the model was trained with; else ada-002 vectors (h_llp/h_vci).
  if (model->text_encoder() == text.name()) opt.text_embedder = &text;
  std::unique_ptr<osmi::Pipeline> pipe;
  if (!(s = osmi::Pipeline::create(*model, opt, &pipe)).ok()) return std::fprintf(stderr, "%s\n", s.message().c_str()), 1;

  // Stand-ins for the camera, SAM and the point cloud the robot already has in memory.
  std::vector<uint8_t> rgb(640 * 480 * 3, 90), sam(640 * 480 * 3, 0);
  std::vector<float> xyz(3 * 1000), feats(1000 * mi.d_os, 0.1f), llp(mi.d_llp, 0.02f), vci(mi.d_vci, 0.02f);
  for (size_t i = 0; i < xyz.size(); ++i) xyz[i] = float(i % 97) * 0.05f;
  osmi::ImageView image{rgb.data(), 640, 480, 3, 0}, seg{sam.data(), 640, 480, 3, 0};
  osmi::PointCloudView cloud{xyz.data(), 1000, 3, feats.data(), 0};

  osmi::FrameInputs in;
  in.image = image;
  in.seg = &seg;
  if (opt.text_embedder) {
    in.instruction = "bring me the pillow closest to the potted plant";
    in.description = "a sofa with two pillows next to a potted plant";
  } else {
    in.h_llp = llp.data(), in.h_vci = vci.data();  // what the robot's embedding service returned
  }
  in.cloud = &cloud;
  in.camera[0] = 0.5, in.camera[1] = 1.2, in.camera[2] = 0.3;
  for (int frame = 0; frame < 3; ++frame) {  // the control loop
    osmi::FrameResult r;
    if (!(s = pipe->run(in, &r)).ok()) return std::fprintf(stderr, "%s\n", s.message().c_str()), 1;
    size_t area = 0;
    for (int i = 0; i < r.width * r.height; ++i) area += r.mask[i] != 0;
    std::printf("frame %d: %.2f ms (%s), first vertex (%.1f, %.1f) px, mask %zu px\n", frame, r.total_ms,
                r.deadline_met ? "met" : "MISSED", r.vertices_px[0], r.vertices_px[1], area);
  }
  return 0;
}
