// OpenCV's own Darknet importer as an independent implementation of the DarkNet-53 backbone:
//   opencv_darknet_features NET.cfg NET.weights INPUT.npy OUTDIR LAYER...
// reads the net with cv::dnn::readNetFromDarknet, feeds INPUT.npy ([1,3,H,W] float32, already
// preprocessed as spec §3) and writes each named layer's output (e.g. shortcut_36) as
// OUTDIR/LAYER.npy (float32, NCHW). Layer fusion is off, so BatchNorm runs as OpenCV's own layer
// (scale/sqrt(var + 1e-6), darknet_io.cpp's eps), not folded into the convolution.
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/dnn.hpp>

#include "io/npy.h"

int main(int argc, char** argv) {
  if (argc < 6) {
    std::fprintf(stderr, "usage: %s NET.cfg NET.weights INPUT.npy OUTDIR LAYER...\n", argv[0]);
    return 2;
  }
  try {
    osmi::io::NpyArray in;
    osmi::Status st = osmi::io::read_npy(argv[3], &in);
    if (!st.ok()) {
      std::fprintf(stderr, "%s\n", st.message().c_str());
      return 1;
    }
    if (in.shape.size() != 4 || in.shape[0] != 1 || in.shape[1] != 3) {
      std::fprintf(stderr, "%s: expected shape [1,3,H,W]\n", argv[3]);
      return 1;
    }
    cv::setNumThreads(1);
    cv::dnn::Net net = cv::dnn::readNetFromDarknet(argv[1], argv[2]);
    net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
    net.enableFusion(false);
    const int sizes[4] = {1, 3, static_cast<int>(in.shape[2]), static_cast<int>(in.shape[3])};
    cv::Mat blob(4, sizes, CV_32F);
    float* p = blob.ptr<float>();
    for (size_t i = 0; i < in.data.size(); ++i) p[i] = static_cast<float>(in.data[i]);
    net.setInput(blob);
    std::vector<cv::String> names(argv + 5, argv + argc);
    std::vector<cv::Mat> outs;
    net.forward(outs, names);
    for (size_t i = 0; i < names.size(); ++i) {
      const cv::Mat& m = outs[i];
      std::vector<int64_t> shape(m.size.p, m.size.p + m.dims);
      std::vector<double> data(m.total());
      const float* q = m.ptr<float>();
      for (size_t k = 0; k < data.size(); ++k) data[k] = q[k];
      st = osmi::io::write_npy(std::string(argv[4]) + "/" + names[i] + ".npy", shape, data, true);
      if (!st.ok()) {
        std::fprintf(stderr, "%s\n", st.message().c_str());
        return 1;
      }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "opencv: %s\n", e.what());
    return 1;
  }
  return 0;
}
