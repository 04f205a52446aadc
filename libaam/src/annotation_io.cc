// AAM-API .asf and ibug .pts landmark files.
//
// Both readers are strict: a file that does not say exactly what the format
// allows is refused with "<file>:<line>: <what>", because a silently
// misread landmark poisons every model built from it. What editors add
// without changing the content is accepted: a UTF-8 byte-order mark and
// CRLF or CR-only line endings.
#include "aam/annotation_io.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <locale>
#include <sstream>
#include <string_view>
#include <system_error>

#include "aam/error.h"
#include "regular_file.h"

namespace aam {
namespace {

// Far above any real markup; bounds what a corrupt count can make us do.
constexpr long kMaxPoints = 1000000;
// Annotation files are a few kilobytes; anything this large is not one.
constexpr std::streamoff kMaxFileBytes = std::streamoff{64} << 20;

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsSpace(s.back())) s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> Split(std::string_view s) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && IsSpace(s[i])) ++i;
    size_t j = i;
    while (j < s.size() && !IsSpace(s[j])) ++j;
    if (j > i) out.push_back(s.substr(i, j - i));
    i = j;
  }
  return out;
}

// Quotes a token for a message, cut short so a binary file cannot flood it.
std::string Quote(std::string_view s) {
  constexpr size_t kMax = 40;
  std::string out = "'";
  for (char c : s.substr(0, kMax)) out += std::isprint(static_cast<unsigned char>(c)) ? c : '?';
  if (s.size() > kMax) out += "...";
  return out + "'";
}

// A whole text file and a cursor over its lines; every failure names the
// file and the 1-based number of the line being read.
class LineReader {
 public:
  explicit LineReader(const std::string& path) : path_(path) {
    // A directory or FIFO is named, never opened (a FIFO would block); a
    // missing file keeps its "cannot open" below.
    std::error_code ec;
    if (std::filesystem::exists(path, ec)) internal::CheckRegularFile(path);
    std::ifstream in(path, std::ios::binary | std::ios::ate);
    if (!in) throw Error(path + ": cannot open file");
    std::streamoff size = in.tellg();
    if (size < 0) throw Error(path + ": cannot read file");
    if (size > kMaxFileBytes) throw Error(path + ": file too large for an annotation");
    text_.resize(static_cast<size_t>(size));
    in.seekg(0);
    if (!in.read(text_.data(), size)) throw Error(path + ": cannot read file");
    // Windows editors often start UTF-8 text with a byte-order mark; it
    // carries nothing for these ASCII formats.
    if (text_.rfind("\xEF\xBB\xBF", 0) == 0) pos_ = 3;
    if (text_.rfind("\xFF\xFE", 0) == 0 || text_.rfind("\xFE\xFF", 0) == 0)
      throw Error(path + ": UTF-16 text (it starts with a UTF-16 byte-order mark) is not supported: save it as UTF-8");
  }

  // The next line, without its end-of-line; false at the end of the file.
  // LF, CRLF and a lone CR (classic Mac OS) all end a line: a CR is never
  // part of a field, so taking it as a break cannot misread a valid file.
  bool Next(std::string_view* line) {
    if (pos_ >= text_.size()) return false;
    size_t end = text_.find_first_of("\r\n", pos_);
    if (end == std::string::npos) end = text_.size();
    *line = std::string_view(text_).substr(pos_, end - pos_);
    pos_ = end + (text_.compare(end, 2, "\r\n") == 0 ? 2 : 1);
    ++line_;
    return true;
  }

  // The next line that is neither blank nor a '#' comment (when the format
  // has comments); false at the end of the file.
  bool NextContent(std::string_view* line, bool comments) {
    while (Next(line)) {
      std::string_view t = Trim(*line);
      if (t.empty() || (comments && t.front() == '#')) continue;
      *line = t;
      return true;
    }
    return false;
  }

  [[noreturn]] void Fail(const std::string& what) const {
    throw Error(path_ + ":" + std::to_string(std::max(line_, 1)) + ": " + what);
  }

  long ParseInt(std::string_view token, const char* what) const {
    long v = 0;
    auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), v);
    if (ec == std::errc::result_out_of_range) Fail(std::string(what) + " " + Quote(token) + " is out of range");
    if (ec != std::errc() || end != token.data() + token.size())
      Fail(std::string(what) + ": expected an integer, got " + Quote(token));
    return v;
  }

  double ParseDouble(std::string_view token, const char* what) const {
    std::string_view digits = token;
    // from_chars refuses a leading '+', which some writers emit.
    if (digits.size() > 1 && digits.front() == '+' && digits[1] != '-') digits.remove_prefix(1);
    double v = 0;
    auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), v);
    if (ec == std::errc::result_out_of_range) Fail(std::string(what) + " " + Quote(token) + " is out of range");
    if (ec != std::errc() || end != digits.data() + digits.size())
      Fail(std::string(what) + ": expected a number, got " + Quote(token));
    if (!std::isfinite(v)) Fail(std::string(what) + " " + Quote(token) + " is not a finite number");
    return v;
  }

 private:
  std::string path_;
  std::string text_;
  size_t pos_ = 0;
  int line_ = 0;
};

Shape ToShape(const std::vector<double>& xy) {
  Shape s(2, static_cast<Eigen::Index>(xy.size() / 2));
  std::copy(xy.begin(), xy.end(), s.data());
  return s;
}

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw Error(path + ": cannot open file for writing");
  out.write(text.data(), static_cast<std::streamsize>(text.size()));
  out.close();
  if (!out) throw Error(path + ": write failed");
}

std::ostringstream NumberStream() {
  std::ostringstream out;
  out.imbue(std::locale::classic());  // a '.' decimal point whatever the global locale
  out << std::setprecision(17);
  return out;
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

}  // namespace

Annotation ReadAsf(const std::string& path, int image_width, int image_height) {
  if (image_width <= 0 || image_height <= 0)
    throw Error(path + ": ReadAsf needs a positive image size, got " + std::to_string(image_width) +
                "x" + std::to_string(image_height));
  LineReader in(path);
  std::string_view line;
  if (!in.NextContent(&line, true)) in.Fail("no point count: the file has no data lines");
  std::vector<std::string_view> fields = Split(line);
  if (fields.size() != 1) in.Fail("expected the point count alone on its line, got " + Quote(line));
  const long n = in.ParseInt(fields[0], "point count");
  if (n < 1 || n > kMaxPoints)
    in.Fail("point count " + std::to_string(n) + " is outside [1, " + std::to_string(kMaxPoints) + "]");

  Annotation a;
  std::vector<double> xy;
  for (long i = 0; i < n; ++i) {
    const std::string row = "point row " + std::to_string(i) + " of " + std::to_string(n);
    if (!in.NextContent(&line, true)) in.Fail("file ends before " + row + " (fewer rows than declared)");
    fields = Split(line);
    // AAM-API files may append three <user> fields (e.g. IMM 14-5f.asf):
    // accepted and checked as numbers, not kept.
    if (fields.size() == 10) {
      for (size_t k = 7; k < 10; ++k) in.ParseDouble(fields[k], "user field");
      fields.resize(7);
    }
    if (fields.size() != 7)
      in.Fail(row + ": expected 7 (or 10 with user fields) <path#> <type> <x rel> <y rel> <point#> <connects from> "
              "<connects to>, got " + std::to_string(fields.size()) + " in " + Quote(line) +
              (fields.size() == 1 ? " (fewer rows than declared?)" : ""));
    LandmarkInfo info;
    long path_index = in.ParseInt(fields[0], "path#");
    long flags = in.ParseInt(fields[1], "point type");
    double x_rel = in.ParseDouble(fields[2], "x rel");
    double y_rel = in.ParseDouble(fields[3], "y rel");
    long index = in.ParseInt(fields[4], "point#");
    long from = in.ParseInt(fields[5], "connects from");
    long to = in.ParseInt(fields[6], "connects to");
    if (path_index < 0 || path_index > kMaxPoints) in.Fail(row + ": path# " + std::to_string(path_index) + " is out of range");
    if (flags < 0 || flags > 15) in.Fail(row + ": point type " + std::to_string(flags) + " has bits outside 0..3 set");
    if (index != i) in.Fail("point# " + std::to_string(index) + " out of order: expected " + std::to_string(i));
    if (from < 0 || from >= n || to < 0 || to >= n)
      in.Fail(row + ": connectivity " + std::to_string(from) + " -> " + std::to_string(to) +
              " is outside [0, " + std::to_string(n - 1) + "]");
    if (!(x_rel >= 0 && x_rel <= 1 && y_rel >= 0 && y_rel <= 1))
      in.Fail(row + ": relative coordinates (" + std::string(fields[2]) + ", " + std::string(fields[3]) +
              ") are outside [0, 1]");
    info.path = static_cast<int>(path_index);
    info.flags = static_cast<int>(flags);
    info.connects_from = static_cast<int>(from);
    info.connects_to = static_cast<int>(to);
    a.topology.push_back(info);
    // The spec defines x rel = x / width (not width - 1), so this inverts it.
    xy.push_back(x_rel * image_width);
    xy.push_back(y_rel * image_height);
  }
  a.points = ToShape(xy);

  // The host image line is optional: hand-made files often omit it.
  if (in.NextContent(&line, true)) {
    fields = Split(line);
    if (fields.size() == 7 || fields.size() == 10) in.Fail("more point rows than the declared " + std::to_string(n));
    a.image_file = std::string(line);
    if (in.NextContent(&line, true)) in.Fail("unexpected content after the host image name: " + Quote(line));
  }
  return a;
}

void WriteAsf(const std::string& path, const Annotation& annotation, int image_width,
              int image_height) {
  if (image_width <= 0 || image_height <= 0)
    throw Error(path + ": WriteAsf needs a positive image size, got " + std::to_string(image_width) +
                "x" + std::to_string(image_height));
  const Shape& p = annotation.points;
  const long n = p.cols();
  if (n < 1 || n > kMaxPoints) throw Error(path + ": cannot write " + std::to_string(n) + " points");
  if (!annotation.topology.empty() && static_cast<long>(annotation.topology.size()) != n)
    throw Error(path + ": topology has " + std::to_string(annotation.topology.size()) +
                " entries for " + std::to_string(n) + " points");
  if (annotation.image_file.find_first_of("\r\n") != std::string::npos)
    throw Error(path + ": host image name contains a line break");

  std::ostringstream out = NumberStream();
  out << "######################################################################\n"
         "#\n#    AAM Shape File  -  written by libaam\n#\n"
         "######################################################################\n\n"
         "#\n# number of model points\n#\n"
      << n << "\n\n#\n# model points\n#\n"
         "# format: <path#> <type> <x rel.> <y rel.> <point#> <connects from> <connects to>\n#\n";
  for (long i = 0; i < n; ++i) {
    LandmarkInfo info;
    if (annotation.topology.empty()) {
      info.connects_from = static_cast<int>((i + n - 1) % n);
      info.connects_to = static_cast<int>((i + 1) % n);
    } else {
      info = annotation.topology[i];
      if (info.connects_from < 0 || info.connects_from >= n || info.connects_to < 0 ||
          info.connects_to >= n || info.flags < 0 || info.flags > 15 || info.path < 0)
        throw Error(path + ": topology entry " + std::to_string(i) + " is invalid");
    }
    double x_rel = p(0, i) / image_width, y_rel = p(1, i) / image_height;
    if (!(x_rel >= 0 && x_rel <= 1 && y_rel >= 0 && y_rel <= 1))
      throw Error(path + ": point " + std::to_string(i) + " lies outside the " +
                  std::to_string(image_width) + "x" + std::to_string(image_height) + " image");
    out << info.path << " \t" << info.flags << " \t" << x_rel << " \t" << y_rel << " \t" << i
        << " \t" << info.connects_from << " \t" << info.connects_to << "\n";
  }
  out << "\n#\n# host image\n#\n";
  if (!annotation.image_file.empty()) out << annotation.image_file << "\n";
  WriteText(path, out.str());
}

Annotation ReadPts(const std::string& path, int image_width, int image_height) {
  if (image_width < 0 || image_height < 0)
    throw Error(path + ": ReadPts got a negative image size");
  const bool check_bounds = image_width > 0 && image_height > 0;
  LineReader in(path);
  std::string_view line;

  // "key: value" header line with an integer value.
  auto header = [&](std::string_view key) {
    if (!in.NextContent(&line, false)) in.Fail("file ends before the '" + std::string(key) + ":' line");
    size_t colon = line.find(':');
    if (colon == std::string_view::npos || Trim(line.substr(0, colon)) != key)
      in.Fail("expected '" + std::string(key) + ": <number>', got " + Quote(line));
    std::string_view value = Trim(line.substr(colon + 1));
    std::vector<std::string_view> fields = Split(value);
    if (fields.size() != 1) in.Fail("expected one number after '" + std::string(key) + ":', got " + Quote(value));
    return in.ParseInt(fields[0], key.data());
  };
  const long version = header("version");
  if (version != 1) in.Fail("unsupported .pts version " + std::to_string(version));
  const long n = header("n_points");
  if (n < 1 || n > kMaxPoints)
    in.Fail("n_points " + std::to_string(n) + " is outside [1, " + std::to_string(kMaxPoints) + "]");
  if (!in.NextContent(&line, false) || line != "{") in.Fail("expected '{' after n_points");

  std::vector<double> xy;
  for (long i = 0; i < n; ++i) {
    if (!in.NextContent(&line, false)) in.Fail("file ends after " + std::to_string(i) + " of " + std::to_string(n) + " points");
    if (line == "}")
      in.Fail("'}' after " + std::to_string(i) + " points, but n_points is " + std::to_string(n));
    std::vector<std::string_view> fields = Split(line);
    if (fields.size() != 2) in.Fail("expected 'x y' for point " + std::to_string(i) + ", got " + Quote(line));
    double x = in.ParseDouble(fields[0], "x");
    double y = in.ParseDouble(fields[1], "y");
    if (check_bounds && !(x >= 0 && x <= image_width && y >= 0 && y <= image_height))
      in.Fail("point " + std::to_string(i) + " (" + std::string(fields[0]) + ", " + std::string(fields[1]) +
              ") lies outside the " + std::to_string(image_width) + "x" + std::to_string(image_height) + " image");
    xy.push_back(x);
    xy.push_back(y);
  }
  if (!in.NextContent(&line, false)) in.Fail("missing '}' after the points");
  if (line != "}") {
    if (Split(line).size() == 2) in.Fail("more points than n_points " + std::to_string(n));
    in.Fail("expected '}', got " + Quote(line));
  }
  if (in.NextContent(&line, false)) in.Fail("unexpected content after '}': " + Quote(line));

  Annotation a;
  a.points = ToShape(xy);
  return a;
}

void WritePts(const std::string& path, const Shape& points) {
  if (points.cols() < 1 || points.cols() > kMaxPoints)
    throw Error(path + ": cannot write " + std::to_string(points.cols()) + " points");
  if (!points.allFinite()) throw Error(path + ": points are not all finite");
  std::ostringstream out = NumberStream();
  out << "version: 1\nn_points: " << points.cols() << "\n{\n";
  for (Eigen::Index i = 0; i < points.cols(); ++i) out << points(0, i) << " " << points(1, i) << "\n";
  out << "}\n";
  WriteText(path, out.str());
}

Annotation ReadAnnotation(const std::string& path, int image_width, int image_height) {
  const size_t dot = path.find_last_of("./");
  const std::string ext = dot == std::string::npos || path[dot] == '/' ? "" : Lower(path.substr(dot));
  if (ext == ".asf") return ReadAsf(path, image_width, image_height);
  if (ext == ".pts") return ReadPts(path, image_width, image_height);
  throw Error(path + ": unknown annotation type (expected .asf or .pts)");
}

}  // namespace aam
