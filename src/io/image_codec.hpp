#pragma once
// Image files in and out. PNG and JPEG — every frame, label map, overlay and report image this
// tool reads or writes — go straight through libpng and libjpeg(-turbo), with the transforms and
// settings of OpenCV 4.6's codecs, so the pixels and files are the ones cv::imread / cv::imencode
// give (tests compare them). Any other format goes to OpenCV's imgcodecs, which lives in the
// optional module (opencv_module.hpp) and is loaded only then. Why not OpenCV for all: Debian's
// imgcodecs pulls in GDAL, gdcm and ~140 libraries, 0.11 s of dynamic loading in every process.
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace frontier_seg {

enum class ImageRead {
  color,      ///< 8-bit BGR, EXIF orientation applied (cv::IMREAD_COLOR)
  unchanged,  ///< the file's own depth and channels, BGR(A) order (cv::IMREAD_UNCHANGED)
};

/// cv::imread: an empty Mat when the file is missing or cannot be decoded.
cv::Mat read_image(const std::string& path, ImageRead mode);
/// cv::imdecode of an in-memory file; one exception: a truncated JPEG decodes as imread decodes
/// the file (its end filled as libjpeg does), where OpenCV's memory source leaves rows unwritten.
cv::Mat decode_image(const std::uint8_t* data, std::size_t size, ImageRead mode);
/// cv::imencode: `ext` as ".png" / ".jpg"; `params` as cv::IMWRITE_* pairs. False when the image
/// cannot be written in that format.
bool encode_image(const std::string& ext, const cv::Mat& image, std::vector<std::uint8_t>& out, const std::vector<int>& params = {});

namespace codec_detail {
/// What the native decoders alone made of a file (tests): declined = not PNG / JPEG, or a variant
/// left to OpenCV; failed = a PNG / JPEG that libpng / libjpeg refused. A failed file does not go to
/// OpenCV: its decoder is the same library on the same bytes, and would only print the error
/// (libpng's and libjpeg's default handlers write to stderr) before returning nothing.
enum class Native { decoded, declined, failed };
Native decode_native(const std::uint8_t* data, std::size_t size, ImageRead mode, cv::Mat& out);
/// A PNG through libpng alone, never the direct path of png_direct.hpp (tests and the fuzzer
/// compare the two).
Native decode_png_libpng(const std::uint8_t* data, std::size_t size, ImageRead mode, cv::Mat& out);
bool encode_native(const std::string& ext, const cv::Mat& image, std::vector<std::uint8_t>& out, const std::vector<int>& params);
}  // namespace codec_detail

}  // namespace frontier_seg
