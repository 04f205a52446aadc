// Reading images, with a size limit checked from the file's header before
// anything is decoded.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

namespace aam {

// The largest image libaam and the tools read: 50 megapixels and 32768
// pixels a side. 4K and 8K UHD frames (3840x2160, 7680x4320 = 33 MP) are
// within it; an 8000x8000 image (64 MP, ~190 MB as BGR before the pyramid
// and warps) is not. A larger image is refused from its header, so a
// hostile or mistaken file cannot cost gigabytes and seconds of decoding.
inline constexpr std::int64_t kMaxImagePixels = 50'000'000;
inline constexpr int kMaxImageSide = 32768;

struct ImageSize {
  int width = 0;
  int height = 0;
};

// The size a PNG, JPEG, BMP or PBM/PGM/PPM file declares in its header, read
// without decoding the pixels; nullopt when the file is none of these or its
// header is cut short. Does not throw for a bad file; the caller decides.
std::optional<ImageSize> PeekImageSize(const std::string& path);

// cv::imread(path, imread_flags) with the checks a user needs:
// throws aam::Error naming the file when it is missing, a directory or not a
// regular file (a FIFO is never opened), when its header declares more than
// kMaxImagePixels or kMaxImageSide ("<file>: 8000x8000 pixels is above the
// limit of ..."; checked before decoding for the formats PeekImageSize
// reads, after it for others), or when OpenCV cannot decode it.
cv::Mat ReadImage(const std::string& path, int imread_flags = cv::IMREAD_COLOR);

}  // namespace aam
