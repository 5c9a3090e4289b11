// Image input/output for the CLI (OpenCV). Kept out of the runtime so the core cross-compiles
// without OpenCV.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace osmi::io {

// Reads an 8-bit RGB or RGBA PNG/JPEG (alpha ignored; 8-bit grayscale is refused, since the
// model was trained on colour). Returns RGB. Throws std::runtime_error with a one-line message.
cv::Mat read_rgb_image(const std::string& flag, const std::string& path);

// Resizes to w x h if needed (area filter when shrinking, bilinear when enlarging) and writes
// planar [3][h][w] floats scaled by pixel_scale (spec §3).
void rgb_to_planar(const cv::Mat& rgb, int w, int h, double pixel_scale, float* out);

// Writes a 0/255 8-bit single-channel PNG.
void write_mask_png(const std::string& path, const std::vector<uint8_t>& mask, int w, int h);

// The image with the mask tinted, the polygon and its vertices drawn and a caption.
void write_overlay(const std::string& path, const cv::Mat& rgb, const std::vector<uint8_t>& mask,
                   const std::vector<double>& xy, const std::string& caption);

}  // namespace osmi::io
