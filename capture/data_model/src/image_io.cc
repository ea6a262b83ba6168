#include "facecast/model/image_io.h"

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace facecast {

Status WritePng(const std::string& path, const ImageRgb8& image) {
  if (image.empty()) return InvalidArgument("cannot write an empty image to " + path);
  cv::Mat rgb(image.height, image.width, CV_8UC3, const_cast<uint8_t*>(image.pixels.data()));
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  try {
    if (!cv::imwrite(path, bgr, {cv::IMWRITE_PNG_COMPRESSION, 1}))
      return IoError("cannot write " + path);
  } catch (const cv::Exception& e) {
    return IoError("cannot write " + path + ": " + e.what());
  }
  return Status::Ok();
}

Result<ImageRgb8> ReadPng(const std::string& path) {
  cv::Mat bgr;
  try {
    bgr = cv::imread(path, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    return InvalidData("cannot read image " + path + ": " + e.what());
  }
  if (bgr.empty()) return InvalidData("cannot read image " + path);
  if (bgr.cols > MapGeometry::kMaxDimension || bgr.rows > MapGeometry::kMaxDimension)
    return InvalidData("image " + path + " is larger than the limit");
  ImageRgb8 image(bgr.cols, bgr.rows);
  cv::Mat rgb(image.height, image.width, CV_8UC3, image.pixels.data());
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return image;
}

Status WritePfm(const std::string& path, int width, int height, const std::vector<float>& values) {
  std::ofstream out(path, std::ios::binary);
  if (!out) return IoError("cannot create " + path);
  // Negative scale = little-endian; PFM stores rows bottom to top.
  out << "Pf\n" << width << " " << height << "\n-1.0\n";
  for (int y = height - 1; y >= 0; --y)
    out.write(reinterpret_cast<const char*>(&values[static_cast<size_t>(y) * width]),
              static_cast<std::streamsize>(sizeof(float) * width));
  if (!out) return IoError("cannot write " + path);
  return Status::Ok();
}

Result<std::vector<float>> ReadPfm(const std::string& path, int* width, int* height) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return IoError("cannot open " + path);
  std::string magic;
  int w = 0, h = 0;
  double scale = 0;
  in >> magic >> w >> h >> scale;
  in.get();
  if (!in || magic != "Pf" || w <= 0 || h <= 0 || w > MapGeometry::kMaxDimension ||
      h > MapGeometry::kMaxDimension || scale >= 0)
    return InvalidData(path + ": not a little-endian single-channel PFM within size limits");
  std::vector<float> values(static_cast<size_t>(w) * h);
  for (int y = h - 1; y >= 0; --y)
    in.read(reinterpret_cast<char*>(&values[static_cast<size_t>(y) * w]),
            static_cast<std::streamsize>(sizeof(float) * w));
  if (!in) return InvalidData(path + ": truncated PFM");
  *width = w;
  *height = h;
  return values;
}

}  // namespace facecast
