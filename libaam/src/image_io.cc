// Image reading with the size limit of aam/image_io.h.
//
// OpenCV 4.6 has its own limits (OPENCV_IO_MAX_IMAGE_PIXELS, 2^30 by
// default), but they are read once when imgcodecs is loaded, so a program
// cannot lower them after start-up, and exceeding them is a cv::Exception
// naming an assertion, not the file. Reading the few header bytes of the
// formats the loaders list is cheap and states the cause.
#include "aam/image_io.h"

#include <algorithm>
#include <cctype>
#include <climits>
#include <fstream>

#include "aam/error.h"
#include "regular_file.h"

namespace aam {
namespace {

// The first bytes of a file (at most `n`).
std::string Head(const std::string& path, size_t n) {
  std::ifstream in(path, std::ios::binary);
  std::string bytes(n, '\0');
  in.read(bytes.data(), static_cast<std::streamsize>(n));
  bytes.resize(static_cast<size_t>(std::max<std::streamsize>(in.gcount(), 0)));
  return bytes;
}

uint32_t Byte(const std::string& b, size_t at) { return static_cast<unsigned char>(b[at]); }
uint32_t Be16(const std::string& b, size_t at) { return Byte(b, at) << 8 | Byte(b, at + 1); }
uint32_t Be32(const std::string& b, size_t at) { return Be16(b, at) << 16 | Be16(b, at + 2); }
uint32_t Le16(const std::string& b, size_t at) { return Byte(b, at) | Byte(b, at + 1) << 8; }
uint32_t Le32(const std::string& b, size_t at) { return Le16(b, at) | Le16(b, at + 2) << 16; }

int ClampToInt(int64_t v) { return static_cast<int>(std::min<int64_t>(v, INT_MAX)); }

std::optional<ImageSize> Sized(int64_t width, int64_t height) {
  if (width <= 0 || height <= 0) return std::nullopt;
  return ImageSize{ClampToInt(width), ClampToInt(height)};
}

std::optional<ImageSize> PngSize(const std::string& h) {
  // Signature, then the IHDR chunk: length, "IHDR", width, height (big-endian).
  if (h.size() < 24 || h.compare(12, 4, "IHDR") != 0) return std::nullopt;
  return Sized(Be32(h, 16), Be32(h, 20));
}

std::optional<ImageSize> BmpSize(const std::string& h) {
  if (h.size() < 26) return std::nullopt;
  const uint32_t dib_size = Le32(h, 14);
  if (dib_size == 12) return Sized(Le16(h, 18), Le16(h, 20));  // OS/2 BITMAPCOREHEADER
  // BITMAPINFOHEADER and later: signed 32-bit, a negative height is top-down.
  const int64_t width = static_cast<int32_t>(Le32(h, 18));
  const int64_t height = static_cast<int32_t>(Le32(h, 22));
  return Sized(width, height < 0 ? -height : height);
}

std::optional<ImageSize> PnmSize(const std::string& h) {
  // "P5", then width and height as decimal text; whitespace and '#' comments
  // (to the end of the line) between the fields.
  size_t i = 2;
  int64_t fields[2] = {0, 0};
  for (int64_t& field : fields) {
    for (;;) {
      while (i < h.size() && std::isspace(static_cast<unsigned char>(h[i]))) ++i;
      if (i < h.size() && h[i] == '#') {
        while (i < h.size() && h[i] != '\n' && h[i] != '\r') ++i;
        continue;
      }
      break;
    }
    const size_t start = i;
    while (i < h.size() && std::isdigit(static_cast<unsigned char>(h[i])) && field <= INT_MAX)
      field = field * 10 + (h[i++] - '0');
    if (i == start || i >= h.size()) return std::nullopt;  // no number, or cut short
  }
  return Sized(fields[0], fields[1]);
}

std::optional<ImageSize> JpegSize(const std::string& path) {
  // Walks the marker segments to the first start-of-frame (SOFn: C0-CF but
  // DHT C4, JPG C8 and DAC CC), whose payload is precision, height, width.
  std::ifstream in(path, std::ios::binary);
  auto read = [&](std::streamoff at, size_t n) {
    std::string b(n, '\0');
    in.clear();
    in.seekg(at);
    in.read(b.data(), static_cast<std::streamsize>(n));
    return in.gcount() == static_cast<std::streamsize>(n) ? b : std::string();
  };
  std::streamoff pos = 2;
  constexpr int kMaxSegments = 4096;
  for (int k = 0; k < kMaxSegments; ++k) {
    std::string b = read(pos, 2);
    if (b.empty() || Byte(b, 0) != 0xFF) return std::nullopt;
    while (Byte(b, 1) == 0xFF) {  // fill bytes before a marker
      b = read(++pos, 2);
      if (b.empty()) return std::nullopt;
    }
    const uint32_t marker = Byte(b, 1);
    pos += 2;
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD8)) continue;  // no payload
    if (marker == 0xD9 || marker == 0xDA) return std::nullopt;             // end or scan before a frame
    const std::string segment = read(pos, 7);
    if (segment.empty()) return std::nullopt;
    const uint32_t length = Be16(segment, 0);
    if (length < 2) return std::nullopt;
    if (marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC)
      return Sized(Be16(segment, 5), Be16(segment, 3));
    pos += length;
  }
  return std::nullopt;
}

bool AboveLimit(int64_t width, int64_t height) {
  return width > kMaxImageSide || height > kMaxImageSide || width * height > kMaxImagePixels;
}

void CheckLimit(const std::string& path, int64_t width, int64_t height) {
  if (!AboveLimit(width, height)) return;
  throw Error(path + ": " + std::to_string(width) + "x" + std::to_string(height) +
              " pixels is above the limit of " + std::to_string(kMaxImagePixels / 1000000) +
              " megapixels and " + std::to_string(kMaxImageSide) + " pixels a side");
}

}  // namespace

std::optional<ImageSize> PeekImageSize(const std::string& path) {
  const std::string h = Head(path, 4096);
  if (h.size() >= 8 && h.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0) return PngSize(h);
  if (h.size() >= 3 && Byte(h, 0) == 0xFF && Byte(h, 1) == 0xD8 && Byte(h, 2) == 0xFF) return JpegSize(path);
  if (h.size() >= 2 && h[0] == 'B' && h[1] == 'M') return BmpSize(h);
  if (h.size() >= 3 && h[0] == 'P' && h[1] >= '1' && h[1] <= '6' && std::isspace(static_cast<unsigned char>(h[2])))
    return PnmSize(h);
  return std::nullopt;
}

cv::Mat ReadImage(const std::string& path, int imread_flags) {
  internal::CheckRegularFile(path);
  if (const std::optional<ImageSize> size = PeekImageSize(path)) CheckLimit(path, size->width, size->height);
  cv::Mat image;
  try {
    image = cv::imread(path, imread_flags);
  } catch (const cv::Exception& e) {
    throw Error(path + ": cannot read image: " + e.what());
  }
  if (image.empty()) throw Error(path + ": cannot read image");
  // Formats without a header reader above (TIFF, WebP, ...) are checked now.
  CheckLimit(path, image.cols, image.rows);
  return image;
}

}  // namespace aam
