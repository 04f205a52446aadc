// aam-score: compares aam-track's JSON lines with ground truth (aam-synth's
// CSV or per-frame .pts files) and prints the landmark error of the first
// object of each frame.
//
// Nothing here is lenient: a fit that cannot be compared (other point
// count), inputs with nothing to compare and malformed lines are errors
// naming file and line, so a wrong run can never print a perfect score.
#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "aam/annotation_io.h"
#include "aam/error.h"
#include "tool_common.h"

namespace {

namespace fs = std::filesystem;
using aam::Error;
using aam::tools::UsageError;

constexpr char kTool[] = "aam-score";
constexpr char kUsage[] =
    "usage: aam-score --truth TRUTH --fits FITS.jsonl\n"
    "\n"
    "Compares aam-track's JSON lines (FITS.jsonl) with the ground truth and prints\n"
    "the frames, the frames with a fit, the frames lost while the object was\n"
    "present, and the mean and max landmark error (pixels) of each frame's first\n"
    "object.\n"
    "\n"
    "TRUTH is one of:\n"
    "  FILE.csv       aam-synth's groundtruth.csv (frame,present,x0,y0,...); a\n"
    "                 frame it does not list is not in the truth\n"
    "  DIR            a directory of ibug .pts files, one per frame; the frame\n"
    "                 number is the last number in the file name (frame_00042.pts\n"
    "                 is frame 42), as aam-track numbers an image sequence\n"
    "                 (--start-number keeps the files' numbers)\n"
    "  PATTERN        a printf pattern with one %d conversion naming frame n's\n"
    "                 .pts file, e.g. sequence/frame_%05d.pts\n"
    "In a DIR a frame between the first and the last file that has no file of\n"
    "its own has no object (aam-synth writes no .pts while the object is out of\n"
    "view); with a PATTERN a frame without its file is not in the truth. Frames\n"
    "that are not in the truth are counted, not scored.\n"
    "\n"
    "Errors (exit status 1), named as FILE:LINE: a fit whose point count differs\n"
    "from the truth's, a malformed line or number, no fits at all, or no frame of\n"
    "the fits in the truth.\n";

// One frame of ground truth; `points` is empty when the object is absent.
struct TruthFrame {
  std::vector<double> xy;  // x0, y0, x1, y1, ...
  std::string where;       // "file:line" or the .pts file, for messages
};

std::string At(const std::string& path, int line) { return path + ":" + std::to_string(line); }

// Quotes a token for a message, cut short so a binary file cannot flood it.
std::string Quote(std::string_view s) {
  constexpr size_t kMax = 40;
  std::string out = "'";
  for (char c : s.substr(0, kMax)) out += std::isprint(static_cast<unsigned char>(c)) ? c : '?';
  if (s.size() > kMax) out += "...";
  return out + "'";
}

long ParseLong(std::string_view token, const std::string& where, const std::string& what) {
  long v = 0;
  auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), v);
  if (ec != std::errc() || end != token.data() + token.size() || token.empty())
    throw Error(where + ": " + what + ": expected an integer, got " + Quote(token));
  return v;
}

double ParseNumber(std::string_view token, const std::string& where, const std::string& what) {
  double v = 0;
  auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), v);
  if (ec != std::errc() || end != token.data() + token.size() || token.empty() || !std::isfinite(v))
    throw Error(where + ": " + what + ": expected a number, got " + Quote(token));
  return v;
}

std::vector<std::string_view> SplitCsv(std::string_view line) {
  std::vector<std::string_view> cells;
  for (;;) {
    const size_t comma = line.find(',');
    cells.push_back(line.substr(0, comma));
    if (comma == std::string_view::npos) return cells;
    line.remove_prefix(comma + 1);
  }
}

// Ground truth in any of the three forms; Find(frame) is nullopt for a
// frame the truth does not cover.
class Truth {
 public:
  explicit Truth(const std::string& spec);
  std::optional<TruthFrame> Find(long frame) const;
  const std::string& spec() const { return spec_; }

 private:
  void ReadCsv();
  void ReadDirectory();
  static TruthFrame FromPts(const std::string& path);

  std::string spec_;
  std::string pattern_;  // PATTERN form: frames are read when asked for
  bool is_directory_ = false;
  std::map<long, TruthFrame> frames_;
};

// True when `s` holds exactly one %d, %0Nd, %Nd, %i or %u conversion ("%%"
// is a literal '%'): the rule of aam-track's image patterns.
bool IsFramePattern(const std::string& s) {
  int conversions = 0;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] != '%') continue;
    if (++i < s.size() && s[i] == '%') continue;
    while (i < s.size() && std::isdigit(static_cast<unsigned char>(s[i]))) ++i;
    if (i >= s.size() || (s[i] != 'd' && s[i] != 'i' && s[i] != 'u')) return false;
    ++conversions;
  }
  return conversions == 1;
}

Truth::Truth(const std::string& spec) : spec_(spec) {
  if (spec.find('%') != std::string::npos) {
    if (!IsFramePattern(spec))
      throw UsageError("--truth: '" + spec + "' is not a pattern with one %d conversion (e.g. frame_%05d.pts)");
    pattern_ = spec;
    return;
  }
  std::error_code ec;
  if (fs::is_directory(spec, ec)) {
    ReadDirectory();
    return;
  }
  aam::tools::CheckRegularFile(spec);
  std::string ext = fs::path(spec).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext != ".csv")
    throw UsageError("--truth: expected a .csv file, a directory of .pts files or a frame_%05d.pts pattern, got '" +
                     spec + "'");
  ReadCsv();
}

void Truth::ReadCsv() {
  std::ifstream in(spec_);
  if (!in) throw Error(spec_ + ": cannot open");
  std::string line;
  if (!std::getline(in, line)) throw Error(spec_ + ": empty file (expected the header frame,present,x0,y0,...)");
  if (!line.empty() && line.back() == '\r') line.pop_back();
  const std::vector<std::string_view> header_view = SplitCsv(line);
  if (header_view.size() < 2 || header_view[0] != "frame" || header_view[1] != "present")
    throw Error(At(spec_, 1) + ": expected the header frame,present,x0,y0,..., got " + Quote(line));
  const std::vector<std::string> header(header_view.begin(), header_view.end());
  int lineno = 1;
  std::map<long, int> line_of;
  while (std::getline(in, line)) {
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    const std::string where = At(spec_, lineno);
    const std::vector<std::string_view> cells = SplitCsv(line);
    if (cells.size() != header.size())
      throw Error(where + ": " + std::to_string(cells.size()) + " columns, the header has " +
                  std::to_string(header.size()));
    const long frame = ParseLong(cells[0], where, "frame");
    if (cells[1] != "0" && cells[1] != "1") throw Error(where + ": present: expected 0 or 1, got " + Quote(cells[1]));
    if (auto [it, fresh] = line_of.emplace(frame, lineno); !fresh)
      throw Error(where + ": frame " + std::to_string(frame) + " again (first on line " + std::to_string(it->second) +
                  ")");
    TruthFrame t;
    t.where = where;
    if (cells[1] == "1") {
      if ((cells.size() - 2) % 2 != 0) throw Error(where + ": an odd number of coordinates");
      for (size_t i = 2; i < cells.size(); ++i) t.xy.push_back(ParseNumber(cells[i], where, header[i]));
    }
    frames_[frame] = std::move(t);
  }
}

void Truth::ReadDirectory() {
  std::error_code ec;
  std::map<long, std::string> file_of;
  for (fs::directory_iterator it(spec_, ec), end; !ec && it != end; it.increment(ec)) {
    std::string ext = it->path().extension().string();
    for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (ext != ".pts") continue;
    const std::string name = it->path().stem().string();
    const size_t last = name.find_last_of("0123456789");
    if (last == std::string::npos)
      throw Error(it->path().string() + ": no frame number in the file name (expected e.g. frame_00042.pts)");
    const size_t first = name.find_last_not_of("0123456789", last);
    const std::string digits = name.substr(first == std::string::npos ? 0 : first + 1,
                                           last - (first == std::string::npos ? 0 : first + 1) + 1);
    const long frame = ParseLong(digits, it->path().string(), "frame number");
    if (auto [f, fresh] = file_of.emplace(frame, it->path().string()); !fresh)
      throw Error(spec_ + ": " + f->second + " and " + it->path().string() + " are both frame " +
                  std::to_string(frame));
  }
  if (ec) throw Error(spec_ + ": cannot list directory: " + ec.message());
  if (file_of.empty()) throw Error(spec_ + ": directory holds no .pts files");
  is_directory_ = true;
  for (const auto& [frame, path] : file_of) frames_[frame] = FromPts(path);
}

TruthFrame Truth::FromPts(const std::string& path) {
  const aam::Shape points = aam::ReadPts(path).points;
  TruthFrame t;
  t.xy.assign(points.data(), points.data() + points.size());
  t.where = path;
  return t;
}

std::optional<TruthFrame> Truth::Find(long frame) const {
  if (!pattern_.empty()) {
    char path[4096];
    const int n = std::snprintf(path, sizeof path, pattern_.c_str(), static_cast<int>(frame));
    if (n < 0 || n >= static_cast<int>(sizeof path)) throw Error(pattern_ + ": file name too long");
    std::error_code ec;
    if (!fs::exists(path, ec)) return std::nullopt;
    return FromPts(path);
  }
  const auto it = frames_.find(frame);
  if (it != frames_.end()) return it->second;
  // A directory covers its first to last numbered file; a frame between
  // without a file is one the object has left.
  if (is_directory_ && frame > frames_.begin()->first && frame < frames_.rbegin()->first)
    return TruthFrame{{}, spec_};
  return std::nullopt;
}

// One line of aam-track's output.
struct FitLine {
  long frame = 0;
  std::vector<double> xy;  // the first object's points; empty without one
};

class JsonCursor {
 public:
  JsonCursor(std::string_view text, std::string where) : text_(text), where_(std::move(where)) {}
  void SkipSpace() {
    while (pos_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
  }
  bool Peek(char c) {
    SkipSpace();
    return pos_ < text_.size() && text_[pos_] == c;
  }
  void Expect(char c, const char* in) {
    if (!Peek(c)) throw Error(where_ + ": " + in + ": expected '" + c + "', got " + Quote(text_.substr(pos_, 10)));
    ++pos_;
  }
  // A number's characters: up to the next ',', ']', '}' or space.
  std::string_view Token() {
    SkipSpace();
    const size_t start = pos_;
    while (pos_ < text_.size() && std::string_view(",]} \t\r").find(text_[pos_]) == std::string_view::npos) ++pos_;
    return text_.substr(start, pos_ - start);
  }
  // Moves past `"key":`; false when the line has no such key after here.
  bool Key(std::string_view key) {
    std::string quoted = "\"";
    quoted.append(key).append("\":");
    const size_t at = text_.find(quoted, pos_);
    if (at == std::string_view::npos) return false;
    pos_ = at + quoted.size();
    return true;
  }

 private:
  std::string_view text_;
  std::string where_;
  size_t pos_ = 0;
};

FitLine ParseFitLine(const std::string& line, const std::string& where) {
  FitLine fit;
  JsonCursor json(line, where);
  if (!json.Key("frame")) throw Error(where + ": no \"frame\" field (not a line of aam-track's output)");
  fit.frame = ParseLong(json.Token(), where, "frame");
  if (!json.Key("objects")) throw Error(where + ": no \"objects\" field (not a line of aam-track's output)");
  json.Expect('[', "objects");
  if (json.Peek(']')) return fit;  // no object in this frame
  if (!json.Key("points")) throw Error(where + ": the first object has no \"points\"");
  json.Expect('[', "points");
  if (json.Peek(']')) return fit;
  for (;;) {
    json.Expect('[', "point");
    fit.xy.push_back(ParseNumber(json.Token(), where, "point"));
    json.Expect(',', "point");
    fit.xy.push_back(ParseNumber(json.Token(), where, "point"));
    json.Expect(']', "point");
    if (json.Peek(']')) return fit;
    json.Expect(',', "points");
  }
}

int Run(int argc, char** argv) {
  std::string truth_spec, fits_path;
  for (aam::tools::ArgList args(argc, argv); args.Next();) {
    if (args.Is("--help") || args.Is("-h")) {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (args.Is("--truth")) {
      truth_spec = args.Value();
    } else if (args.Is("--fits")) {
      fits_path = args.Value();
    } else {
      throw UsageError("unknown argument '" + args.arg() + "'");
    }
  }
  if (truth_spec.empty()) throw UsageError("--truth TRUTH is required");
  if (fits_path.empty()) throw UsageError("--fits FITS.jsonl is required");
  aam::tools::CheckRegularFile(fits_path);
  const Truth truth(truth_spec);
  std::ifstream in(fits_path);
  if (!in) throw Error(fits_path + ": cannot open");

  long frames = 0, in_truth = 0, fitted = 0, lost_present = 0, compared = 0;
  double sum = 0, max = 0;
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string where = At(fits_path, lineno);
    const FitLine fit = ParseFitLine(line, where);
    ++frames;
    if (!fit.xy.empty()) ++fitted;
    const std::optional<TruthFrame> t = truth.Find(fit.frame);
    if (!t) continue;
    ++in_truth;
    if (t->xy.empty()) continue;  // the object is absent
    if (fit.xy.empty()) {
      ++lost_present;
      continue;
    }
    if (fit.xy.size() != t->xy.size())
      throw Error(where + ": " + std::to_string(fit.xy.size() / 2) + " points, the truth has " +
                  std::to_string(t->xy.size() / 2) + " (" + t->where + ")");
    double e = 0;
    for (size_t k = 0; k + 1 < fit.xy.size(); k += 2) e += std::hypot(fit.xy[k] - t->xy[k], fit.xy[k + 1] - t->xy[k + 1]);
    e /= static_cast<double>(fit.xy.size() / 2);
    sum += e;
    max = std::max(max, e);
    ++compared;
  }
  if (in.bad()) throw Error(fits_path + ": read failed");
  if (frames == 0) throw Error(fits_path + ": no fits (no line of aam-track's output)");
  if (in_truth == 0)
    throw Error(fits_path + ": none of its " + std::to_string(frames) + " frames is in the truth " + truth.spec() +
                " (do the frame numbers match? see aam-track --start-number)");
  std::printf("frames %ld, with a fit %ld, lost while present %ld, ", frames, fitted, lost_present);
  if (compared > 0) std::printf("mean error %.3f px, max %.3f px", sum / compared, max);
  else std::printf("mean error n/a (no frame with both a fit and the object)");
  if (in_truth < frames) std::printf("; %ld frames not in the truth", frames - in_truth);
  std::printf("\n");
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return aam::tools::RunMain(kTool, Run, argc, argv); }
