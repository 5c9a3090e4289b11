#include "io/image_io.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace osmi::io {

namespace {

// Decoders (libpng, libjpeg) print their own complaints on stderr for damaged data, which would
// break the CLI's one-line-error contract; the failure is reported by the caller instead.
class QuietStderr {
 public:
  QuietStderr() {
    std::fflush(stderr);
    saved_ = ::dup(STDERR_FILENO);
    const int null = ::open("/dev/null", O_WRONLY | O_CLOEXEC);
    if (saved_ >= 0 && null >= 0) ::dup2(null, STDERR_FILENO);
    if (null >= 0) ::close(null);
  }
  ~QuietStderr() {
    std::fflush(stderr);
    if (saved_ >= 0) {
      ::dup2(saved_, STDERR_FILENO);
      ::close(saved_);
    }
  }
  QuietStderr(const QuietStderr&) = delete;
  QuietStderr& operator=(const QuietStderr&) = delete;

 private:
  int saved_ = -1;
};

// PNG colour type from the IHDR chunk (byte 25), or -1 for a file that is not a PNG.
int png_color_type(const std::vector<unsigned char>& b) {
  static const unsigned char kSig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (b.size() < 26 || std::memcmp(b.data(), kSig, 8) != 0) return -1;
  return b[25];
}

}  // namespace

cv::Mat read_rgb_image(const std::string& flag, const std::string& path) {
  std::vector<unsigned char> bytes;
  {
    std::ifstream f(path, std::ios::binary);
    if (!f) throw std::runtime_error(flag + " " + path + ": cannot open: " + std::strerror(errno));
    bytes.assign(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
    if (f.bad()) throw std::runtime_error(flag + " " + path + ": read failed");
  }
  if (bytes.empty()) throw std::runtime_error(flag + " " + path + ": empty file, not an image");
  // OpenCV expands grey + alpha to 4 channels; refuse it like plain grey (trained on colour).
  if (png_color_type(bytes) == 4)
    throw std::runtime_error(flag + " " + path + ": expected an RGB or RGBA image, got 2 channel(s) (grey + alpha)");
  cv::Mat m;
  try {
    QuietStderr quiet;
    m = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception&) {
    m.release();
  }
  if (m.empty()) throw std::runtime_error(flag + " " + path + ": cannot read as a PNG or JPEG image");
  if (m.depth() != CV_8U)
    throw std::runtime_error(flag + " " + path + ": expected 8-bit channels, got " +
                             std::to_string(8 * m.elemSize1()) + "-bit");
  cv::Mat rgb;
  switch (m.channels()) {
    case 3: cv::cvtColor(m, rgb, cv::COLOR_BGR2RGB); break;
    case 4: cv::cvtColor(m, rgb, cv::COLOR_BGRA2RGB); break;
    default:
      throw std::runtime_error(flag + " " + path + ": expected an RGB or RGBA image, got " +
                               std::to_string(m.channels()) + " channel(s)");
  }
  if (rgb.cols < 1 || rgb.rows < 1) throw std::runtime_error(flag + " " + path + ": empty image");
  return rgb;
}

void rgb_to_planar(const cv::Mat& rgb, int w, int h, double pixel_scale, float* out) {
  cv::Mat src = rgb;
  if (rgb.cols != w || rgb.rows != h) {
    const bool shrink = rgb.cols > w || rgb.rows > h;
    cv::resize(rgb, src, cv::Size(w, h), 0, 0, shrink ? cv::INTER_AREA : cv::INTER_LINEAR);
  }
  const size_t plane = size_t(w) * h;
  for (int r = 0; r < h; ++r) {
    const uint8_t* row = src.ptr<uint8_t>(r);
    for (int c = 0; c < w; ++c)
      for (int ch = 0; ch < 3; ++ch)
        out[ch * plane + size_t(r) * w + c] = static_cast<float>(row[3 * c + ch] * pixel_scale);
  }
}

// Spec §16: the mask is an 8-bit PNG whatever the file is called. cv::imwrite would pick the
// codec from the extension (a lossy JPEG for "m.jpg", with values other than 0 and 255), so the
// PNG is encoded here and the bytes written as they are.
void write_mask_png(const std::string& path, const std::vector<uint8_t>& mask, int w, int h) {
  cv::Mat m(h, w, CV_8UC1, const_cast<uint8_t*>(mask.data()));
  std::vector<uint8_t> png;
  bool ok = false;
  try {
    ok = cv::imencode(".png", m, png);
  } catch (const cv::Exception&) {
    ok = false;
  }
  if (!ok) throw std::runtime_error("--mask " + path + ": PNG encoding failed");
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) throw std::runtime_error("--mask " + path + ": cannot write PNG (" + std::strerror(errno) + ")");
  const bool written = std::fwrite(png.data(), 1, png.size(), f) == png.size();
  const int close_rc = std::fclose(f);
  if (!written || close_rc != 0) throw std::runtime_error("--mask " + path + ": cannot write PNG (short write)");
}

void write_overlay(const std::string& path, const cv::Mat& rgb, const std::vector<uint8_t>& mask,
                   const std::vector<double>& xy, const std::string& caption) {
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  const cv::Vec3b tint(40, 200, 255);  // amber, BGR
  for (int r = 0; r < bgr.rows; ++r)
    for (int c = 0; c < bgr.cols; ++c)
      if (mask[size_t(r) * bgr.cols + c]) {
        cv::Vec3b& p = bgr.at<cv::Vec3b>(r, c);
        for (int k = 0; k < 3; ++k) p[k] = static_cast<uint8_t>(0.55 * p[k] + 0.45 * tint[k]);
      }
  const int scale = std::max(1, std::min(bgr.cols, bgr.rows) / 160);
  std::vector<cv::Point> poly;
  for (size_t i = 0; i + 1 < xy.size(); i += 2)
    poly.emplace_back(cvRound(xy[i]), cvRound(xy[i + 1]));
  if (!poly.empty()) {
    cv::polylines(bgr, poly, true, cv::Scalar(0, 255, 0), scale, cv::LINE_AA);
    for (size_t i = 0; i < poly.size(); ++i) {
      cv::circle(bgr, poly[i], 2 * scale, i == 0 ? cv::Scalar(0, 0, 255) : cv::Scalar(255, 255, 255),
                 cv::FILLED, cv::LINE_AA);
    }
  }
  if (!caption.empty()) {
    const double fs = 0.35 * scale;
    int base = 0;
    cv::Size ts = cv::getTextSize(caption, cv::FONT_HERSHEY_SIMPLEX, fs, 1, &base);
    cv::rectangle(bgr, cv::Rect(0, 0, bgr.cols, ts.height + base + 6), cv::Scalar(0, 0, 0), cv::FILLED);
    cv::putText(bgr, caption, cv::Point(3, ts.height + 3), cv::FONT_HERSHEY_SIMPLEX, fs,
                cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  }
  bool ok = false;
  try {
    ok = cv::imwrite(path, bgr);
  } catch (const cv::Exception&) {
    ok = false;
  }
  if (!ok) throw std::runtime_error("--overlay " + path + ": cannot write image");
}

}  // namespace osmi::io
