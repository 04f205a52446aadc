// AnnotatedFolder: listing, templates, versioned atomic reads and writes.
#include "folder.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <set>

#include <nlohmann/json.hpp>

#include "aam/error.h"
#include "aam/image_io.h"

namespace aam::annotate {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Annotation and template files larger than this are refused unread: a
// 10000-point .asf is ~600 KB.
constexpr off_t kMaxAnnotationBytes = 16 << 20;

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool IsImageName(const std::string& name) {
  static const std::set<std::string> kExtensions = {".jpg", ".jpeg", ".png", ".bmp", ".pgm", ".ppm"};
  return kExtensions.count(Lower(fs::path(name).extension().string())) > 0;
}

bool IsValidUtf8(const std::string& s) {
  for (size_t i = 0; i < s.size();) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    const size_t extra = c < 0x80 ? 0 : (c >> 5) == 0x6 ? 1 : (c >> 4) == 0xE ? 2 : (c >> 3) == 0x1E ? 3 : 9;
    if (extra == 9 || i + extra >= s.size() + (extra == 0)) return false;
    for (size_t k = 1; k <= extra; ++k)
      if ((static_cast<unsigned char>(s[i + k]) >> 6) != 0x2) return false;
    i += 1 + extra;
  }
  return true;
}

// FNV-1a, 64 bits: the version of an annotation is the hash of its files'
// bytes, so a change by any program (another tab, the headless
// subcommands, an editor) is seen, and an unchanged file keeps its version.
void Fnv1a(std::uint64_t& h, const std::string& bytes) {
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 0x100000001b3ULL;
  }
}

// A plain file of the folder: nullopt when absent; throws aam::Error for a
// symbolic link, a non-regular file, an oversized or unreadable one. Opened
// with O_NOFOLLOW | O_NONBLOCK, so neither a link nor a FIFO is followed
// or waited on.
std::optional<std::string> ReadPlainFile(const std::string& path, const std::string& shown) {
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0) {
    if (errno == ENOENT) return std::nullopt;
    throw Error(shown + ": " + std::strerror(errno));
  }
  if (S_ISLNK(st.st_mode))
    throw Error(shown + " is a symbolic link: not read (aam-annotate reads and writes only plain files in the folder)");
  if (!S_ISREG(st.st_mode)) throw Error(shown + " is not a regular file");
  if (st.st_size > kMaxAnnotationBytes)
    throw Error(shown + " is " + std::to_string(st.st_size) + " bytes, above the limit of " +
                std::to_string(kMaxAnnotationBytes));
  const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) throw Error(shown + ": cannot open: " + std::strerror(errno));
  std::string bytes;
  char buf[65536];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int e = errno;
      ::close(fd);
      throw Error(shown + ": cannot read: " + std::strerror(e));
    }
    if (n == 0) break;
    bytes.append(buf, static_cast<size_t>(n));
    if (bytes.size() > static_cast<size_t>(kMaxAnnotationBytes)) {
      ::close(fd);
      throw Error(shown + " grew above the limit of " + std::to_string(kMaxAnnotationBytes) + " bytes");
    }
  }
  ::close(fd);
  return bytes;
}

// Writes `bytes` to `path` atomically: a temporary file beside it, fsync,
// rename. Throws FolderError (403 for permissions, 500 otherwise).
void WriteAtomically(const std::string& dir, const std::string& name, const std::string& bytes,
                     std::vector<std::string>* temporaries) {
  const std::string tmp = dir + "/." + name + ".tmp-aam-annotate-" + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_NOFOLLOW | O_CLOEXEC, 0644);
  if (fd < 0) {
    const int e = errno;
    throw FolderError(e == EACCES || e == EPERM || e == EROFS ? 403 : 500,
                      "cannot write in " + dir + ": " + std::strerror(e) +
                          (e == EACCES || e == EPERM || e == EROFS ? " (the folder is read-only)" : ""));
  }
  temporaries->push_back(tmp);
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int e = errno;
      ::close(fd);
      throw FolderError(500, "cannot write " + tmp + ": " + std::strerror(e));
    }
    done += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0)
    throw FolderError(500, "cannot write " + tmp + ": " + std::strerror(errno));
}

void RenameInto(const std::string& dir, const std::string& tmp, const std::string& name) {
  const std::string target = dir + "/" + name;
  if (::rename(tmp.c_str(), target.c_str()) != 0)
    throw FolderError(500, "cannot replace " + target + ": " + std::strerror(errno));
}

void SyncDirectory(const std::string& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

// The annotation text WriteAsf / WritePts produce, through a temporary path
// (they write files; we need the bytes for the atomic write and the hash).
std::string SlurpAndRemove(const std::string& path) {
  std::optional<std::string> bytes = ReadPlainFile(path, path);
  ::unlink(path.c_str());
  return bytes.value_or("");
}

std::vector<LandmarkInfo> TopologyFromPaths(const LandmarkTemplate& t) {
  std::vector<LandmarkInfo> topology(t.num_points);
  const std::set<int> outline(t.outline.begin(), t.outline.end());
  for (size_t p = 0; p < t.paths.size(); ++p) {
    const std::vector<int>& pts = t.paths[p].points;
    const bool closed = t.paths[p].closed;
    const size_t k = pts.size();
    for (size_t j = 0; j < k; ++j) {
      LandmarkInfo& info = topology[pts[j]];
      info.path = static_cast<int>(p);
      info.flags = (closed ? 0 : kPointOpenPath) | (!outline.empty() && !outline.count(pts[j]) ? kPointInner : 0);
      info.connects_from = j > 0 ? pts[j - 1] : (closed ? pts[k - 1] : pts[0]);
      info.connects_to = j + 1 < k ? pts[j + 1] : (closed ? pts[0] : pts[k - 1]);
    }
  }
  return topology;
}

std::string ImageSizeText(int w, int h) { return std::to_string(w) + "x" + std::to_string(h); }

}  // namespace

void WriteFileAtomically(const std::string& dir, const std::string& name, const std::string& bytes) {
  std::vector<std::string> temporaries;
  try {
    WriteAtomically(dir, name, bytes, &temporaries);
    RenameInto(dir, temporaries.at(0), name);
  } catch (...) {
    for (const std::string& t : temporaries) ::unlink(t.c_str());
    throw;
  }
  SyncDirectory(dir);
}

void LandmarkTemplate::Validate(const std::string& where) const {
  if (num_points < 1 || num_points > 10000)
    throw Error(where + ": point count " + std::to_string(num_points) + " is outside [1, 10000]");
  auto check_index = [&](int i, const std::string& what) {
    if (i < 0 || i >= num_points)
      throw Error(where + ": " + what + " names landmark " + std::to_string(i) + ", outside [0, " +
                  std::to_string(num_points - 1) + "]");
  };
  if (!names.empty() && static_cast<int>(names.size()) != num_points)
    throw Error(where + ": " + std::to_string(names.size()) + " names for " + std::to_string(num_points) + " points");
  std::vector<int> seen(num_points, 0);
  for (size_t p = 0; p < paths.size(); ++p) {
    if (paths[p].points.empty()) throw Error(where + ": path " + std::to_string(p) + " is empty");
    for (int i : paths[p].points) {
      check_index(i, "path " + std::to_string(p));
      if (seen[i]++) throw Error(where + ": landmark " + std::to_string(i) + " is in more than one path (or twice in one)");
    }
  }
  for (int i = 0; i < num_points; ++i)
    if (!seen[i]) throw Error(where + ": landmark " + std::to_string(i) + " is in no path");
  for (int i : outline) check_index(i, "the outline");
  for (const auto& [a, b] : mirror) {
    check_index(a, "a mirror pair");
    check_index(b, "a mirror pair");
  }
  if (static_cast<int>(topology.size()) != num_points)
    throw Error(where + ": connectivity for " + std::to_string(topology.size()) + " of " +
                std::to_string(num_points) + " points");
}

LandmarkTemplate DefaultTemplate(int num_points, const std::string& source) {
  LandmarkTemplate t;
  t.num_points = num_points;
  LandmarkTemplate::Path path;
  for (int i = 0; i < num_points; ++i) path.points.push_back(i);
  t.paths.push_back(path);
  t.source = source;
  t.topology = TopologyFromPaths(t);
  return t;
}

LandmarkTemplate ParseTemplateJson(const std::string& text, const std::string& where) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw Error(where + ": not valid JSON: " + e.what());
  }
  if (!j.is_object()) throw Error(where + ": expected a JSON object {\"points\": N, ...}");
  static const std::set<std::string> kKeys = {"points", "names", "paths", "outline", "mirror"};
  for (const auto& [key, value] : j.items())
    if (!kKeys.count(key)) throw Error(where + ": unknown key \"" + key + "\" (known: points, names, paths, outline, mirror)");
  auto as_int = [&](const json& v, const std::string& what) {
    if (!v.is_number_integer()) throw Error(where + ": " + what + " must be a whole number, got " + v.dump());
    return v.get<long long>();
  };
  LandmarkTemplate t;
  if (!j.contains("points")) throw Error(where + ": missing \"points\" (the landmark count)");
  const long long n = as_int(j["points"], "\"points\"");
  if (n < 1 || n > 10000) throw Error(where + ": \"points\" " + std::to_string(n) + " is outside [1, 10000]");
  t.num_points = static_cast<int>(n);
  t.source = where;
  if (j.contains("names")) {
    if (!j["names"].is_array()) throw Error(where + ": \"names\" must be a list of strings");
    for (const json& v : j["names"]) {
      if (!v.is_string()) throw Error(where + ": \"names\" must be a list of strings, got " + v.dump());
      t.names.push_back(v.get<std::string>());
    }
  }
  if (j.contains("paths")) {
    if (!j["paths"].is_array()) throw Error(where + ": \"paths\" must be a list of {\"points\": [...], \"closed\": bool}");
    for (const json& p : j["paths"]) {
      if (!p.is_object() || !p.contains("points") || !p["points"].is_array())
        throw Error(where + ": each path must be {\"points\": [...], \"closed\": true|false}, got " + p.dump());
      LandmarkTemplate::Path path;
      for (const json& i : p["points"]) path.points.push_back(static_cast<int>(std::clamp<long long>(as_int(i, "a path's landmark"), -1, 1 << 30)));
      if (p.contains("closed")) {
        if (!p["closed"].is_boolean()) throw Error(where + ": \"closed\" must be true or false");
        path.closed = p["closed"].get<bool>();
      }
      t.paths.push_back(path);
    }
  } else {
    t.paths = DefaultTemplate(t.num_points, where).paths;
  }
  if (j.contains("outline")) {
    if (!j["outline"].is_array()) throw Error(where + ": \"outline\" must be a list of landmark indices");
    for (const json& i : j["outline"]) t.outline.push_back(static_cast<int>(std::clamp<long long>(as_int(i, "an outline landmark"), -1, 1 << 30)));
  }
  if (j.contains("mirror")) {
    if (!j["mirror"].is_array()) throw Error(where + ": \"mirror\" must be a list of [left, right] pairs");
    for (const json& pair : j["mirror"]) {
      if (!pair.is_array() || pair.size() != 2) throw Error(where + ": a mirror pair must be [left, right], got " + pair.dump());
      t.mirror.emplace_back(static_cast<int>(std::clamp<long long>(as_int(pair[0], "a mirror landmark"), -1, 1 << 30)),
                            static_cast<int>(std::clamp<long long>(as_int(pair[1], "a mirror landmark"), -1, 1 << 30)));
    }
  }
  // Validate the indices before building the connectivity that indexes by them.
  t.topology.resize(t.num_points);
  t.Validate(where);
  t.topology = TopologyFromPaths(t);
  return t;
}

std::string TemplateToJson(const LandmarkTemplate& t) {
  json j;
  j["points"] = t.num_points;
  if (!t.names.empty()) j["names"] = t.names;
  j["paths"] = json::array();
  for (const auto& p : t.paths) j["paths"].push_back({{"points", p.points}, {"closed", p.closed}});
  if (!t.outline.empty()) j["outline"] = t.outline;
  if (!t.mirror.empty()) {
    j["mirror"] = json::array();
    for (const auto& [a, b] : t.mirror) j["mirror"].push_back({a, b});
  }
  return j.dump(2) + "\n";
}

LandmarkTemplate TemplateFromAnnotationFile(const std::string& path, int image_width, int image_height) {
  const std::string ext = Lower(fs::path(path).extension().string());
  if (ext == ".json") {
    std::optional<std::string> text = ReadPlainFile(path, path);
    if (!text) throw Error(path + ": no such file");
    return ParseTemplateJson(*text, path);
  }
  if (ext == ".pts") {
    const Annotation a = ReadPts(path);
    LandmarkTemplate t = DefaultTemplate(static_cast<int>(a.points.cols()), path + " (no paths: a .pts has none)");
    t.paths_known = false;
    return t;
  }
  if (ext != ".asf") throw Error(path + ": a template is a .json, .asf or .pts file");
  const Annotation a = ReadAsf(path, std::max(image_width, 1), std::max(image_height, 1));
  LandmarkTemplate t;
  t.num_points = static_cast<int>(a.points.cols());
  t.source = path;
  t.topology = a.topology;
  std::map<int, LandmarkTemplate::Path> by_path;
  bool any_inner = false;
  for (int i = 0; i < t.num_points; ++i) {
    LandmarkTemplate::Path& p = by_path[a.topology[i].path];
    p.points.push_back(i);
    p.closed = !(a.topology[i].flags & kPointOpenPath);
    any_inner = any_inner || (a.topology[i].flags & kPointInner);
  }
  for (auto& [id, p] : by_path) t.paths.push_back(p);
  if (any_inner)
    for (int i = 0; i < t.num_points; ++i)
      if (!(a.topology[i].flags & kPointInner)) t.outline.push_back(i);
  t.Validate(path);
  return t;
}

AnnotatedFolder::AnnotatedFolder(const std::string& folder, const std::string& template_path) {
  std::error_code ec;
  const fs::file_status status = fs::status(folder, ec);
  if (ec || !fs::exists(status)) throw Error(folder + ": no such directory");
  if (!fs::is_directory(status)) throw Error(folder + ": not a directory");
  path_ = fs::canonical(folder, ec).string();
  if (ec) throw Error(folder + ": " + ec.message());
  writable_ = ::access(path_.c_str(), W_OK) == 0;
  if (!writable_)
    warnings_.push_back(path_ + " is read-only: annotations can be viewed, not saved (" + std::strerror(errno) + ")");
  std::lock_guard<std::mutex> lock(mutex_);
  ScanLocked();
  LoadTemplateLocked(template_path);
  ScanLocked();  // again: the annotated state depends on the template's point count
}

void AnnotatedFolder::LoadTemplateLocked(const std::string& template_path) {
  if (!template_path.empty()) {
    template_ = TemplateFromAnnotationFile(template_path, 1, 1);
    return;
  }
  const std::string own = path_ + "/" + kTemplateFileName;
  if (std::optional<std::string> text = ReadPlainFile(own, own)) {
    template_ = ParseTemplateJson(*text, own);
    return;
  }
  // The first readable annotation of the folder: .asf (with its paths)
  // before .pts, as aam-build prefers it.
  for (const char* ext : {".asf", ".pts"}) {
    for (const auto& [name, entry] : images_) {
      const std::string file = path_ + "/" + fs::path(name).replace_extension(ext).string();
      struct stat st {};
      if (::lstat(file.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) continue;
      try {
        template_ = TemplateFromAnnotationFile(file, entry.width, entry.height);
        return;
      } catch (const Error&) {
        // Reported per image by the scan; the template comes from a good one.
      }
    }
  }
  template_ = LandmarkTemplate{};
  template_.source = "none yet: the first image saved defines it";
}

bool AnnotatedFolder::AdoptTemplateIfUndefined(const LandmarkTemplate& t) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (template_.num_points > 0) return false;
  t.Validate(t.source);
  template_ = t;
  template_unsaved_ = true;
  ScanLocked();
  return true;
}

void AnnotatedFolder::Rescan() {
  std::lock_guard<std::mutex> lock(mutex_);
  ScanLocked();
}

void AnnotatedFolder::ScanLocked() {
  std::map<std::string, ImageEntry> found;
  std::vector<std::string> warnings;
  std::error_code ec;
  const std::string root = path_ + "/";
  for (fs::directory_iterator it(path_, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.empty() || name[0] == '.' || !IsImageName(name)) continue;
    if (!IsValidUtf8(name) || name.find_first_of("\r\n") != std::string::npos) {
      warnings.push_back("skipped an image whose name is not valid UTF-8 text: rename it");
      continue;
    }
    const std::string full = root + name;
    struct stat st {};
    if (::lstat(full.c_str(), &st) != 0) continue;
    if (S_ISLNK(st.st_mode)) {
      std::error_code link_ec;
      const std::string target = fs::canonical(full, link_ec).string();
      if (link_ec || target.compare(0, root.size(), root) != 0 || target.find('/', root.size()) != std::string::npos) {
        warnings.push_back("skipped " + name + ": a symbolic link pointing out of the folder");
        continue;
      }
      if (::stat(full.c_str(), &st) != 0) continue;
    }
    if (!S_ISREG(st.st_mode)) {
      warnings.push_back("skipped " + name + ": not a regular file");
      continue;
    }
    const std::optional<ImageSize> size = PeekImageSize(full);
    if (!size || size->width <= 0 || size->height <= 0) {
      warnings.push_back("skipped " + name + ": not a readable image (its header could not be read)");
      continue;
    }
    if (static_cast<std::int64_t>(size->width) * size->height > kMaxImagePixels ||
        size->width > kMaxImageSide || size->height > kMaxImageSide) {
      warnings.push_back("skipped " + name + ": " + ImageSizeText(size->width, size->height) +
                         " pixels is above the limit");
      continue;
    }
    ImageEntry e;
    e.name = name;
    e.width = size->width;
    e.height = size->height;
    // Keep what an earlier scan decoded (the size after EXIF orientation).
    if (auto old = images_.find(name); old != images_.end()) {
      e.width = old->second.width;
      e.height = old->second.height;
    }
    found[name] = e;
  }
  if (ec) throw Error(path_ + ": cannot list the folder: " + ec.message());
  // Two images with one stem (a.jpg, a.png) would share a.asf and a.pts.
  std::map<std::string, std::vector<std::string>> by_stem;
  for (const auto& [name, e] : found) by_stem[fs::path(name).stem().string()].push_back(name);
  images_ = std::move(found);
  stem_clashes_.clear();
  for (auto& [name, e] : images_) {
    const auto& same = by_stem[fs::path(name).stem().string()];
    if (same.size() > 1) {
      stem_clashes_.insert(name);
      e.error = same[0] + " and " + same[1] + " would share the annotation files " +
                fs::path(name).stem().string() + ".asf/.pts: rename one";
      e.version = "none";
      continue;
    }
    AnnotationRead r = ReadLocked(name);
    e.annotated = r.points.has_value();
    e.version = r.version;
    e.error = r.error;
  }
  scan_warnings_ = std::move(warnings);
}

std::vector<std::string> AnnotatedFolder::warnings() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::string> all = warnings_;
  all.insert(all.end(), scan_warnings_.begin(), scan_warnings_.end());
  return all;
}

LandmarkTemplate AnnotatedFolder::landmark_template() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return template_;
}

std::vector<ImageEntry> AnnotatedFolder::Images() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<ImageEntry> list;
  for (const auto& [name, e] : images_) list.push_back(e);
  return list;
}

AnnotatedFolder::Files AnnotatedFolder::FilesOf(const std::string& name) const {
  Files f;
  f.image = path_ + "/" + name;
  const std::string stem = fs::path(name).stem().string();
  f.asf = stem + ".asf";
  f.pts = stem + ".pts";
  return f;
}

std::string AnnotatedFolder::ImagePath(const std::string& name) const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!images_.count(name)) throw FolderError(404, "no image '" + name + "' in the folder");
  return path_ + "/" + name;
}

AnnotationRead AnnotatedFolder::Read(const std::string& name) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = images_.find(name);
  if (it == images_.end()) throw FolderError(404, "no image '" + name + "' in the folder");
  if (stem_clashes_.count(name))
    return {std::nullopt, it->second.version, it->second.error};
  return ReadLocked(name);
}

AnnotationRead AnnotatedFolder::ReadLocked(const std::string& name) const {
  const ImageEntry& entry = images_.at(name);
  const Files f = FilesOf(name);
  AnnotationRead r;
  std::optional<std::string> asf, pts;
  try {
    asf = ReadPlainFile(path_ + "/" + f.asf, f.asf);
    pts = ReadPlainFile(path_ + "/" + f.pts, f.pts);
  } catch (const Error& e) {
    r.version = "unreadable";
    r.error = e.what();
    return r;
  }
  if (!asf && !pts) {
    r.version = "none";
    return r;
  }
  std::uint64_t h = 0xcbf29ce484222325ULL;
  Fnv1a(h, asf.value_or(""));
  Fnv1a(h, std::string(1, '\0'));
  Fnv1a(h, pts.value_or(""));
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
  r.version = hex;
  const std::string used = asf ? f.asf : f.pts;
  try {
    const Annotation a = asf ? ReadAsf(path_ + "/" + f.asf, entry.width, entry.height)
                             : ReadPts(path_ + "/" + f.pts, entry.width, entry.height);
    if (template_.num_points > 0 && a.points.cols() != template_.num_points) {
      r.error = used + " has " + std::to_string(a.points.cols()) + " points, the template (" +
                template_.source + ") " + std::to_string(template_.num_points);
      return r;
    }
    r.points = a.points;
  } catch (const Error& e) {
    // ReadAsf/ReadPts name the file by its full path: keep the message as is.
    r.error = e.what();
  }
  return r;
}

std::string AnnotatedFolder::Write(const std::string& name, const Shape& points, const std::string& base_version) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = images_.find(name);
  if (it == images_.end()) throw FolderError(404, "no image '" + name + "' in the folder");
  ImageEntry& entry = it->second;
  if (stem_clashes_.count(name))
    throw FolderError(409, entry.error + "; nothing was written");
  const AnnotationRead current = ReadLocked(name);
  if (!current.error.empty())
    throw FolderError(409, "the existing annotation of " + name + " cannot be read (" + current.error +
                               "): fix or remove it; it was not overwritten");
  if (current.version != base_version)
    throw FolderError(409, name + " was saved elsewhere (another tab or program) after you loaded it: "
                           "reload it to see that version; nothing was overwritten");
  if (!writable_ && ::access(path_.c_str(), W_OK) != 0)
    throw FolderError(403, "cannot write in " + path_ + ": " + std::strerror(errno) +
                               " (the folder is read-only); the points are kept in the page");
  const int n = static_cast<int>(points.cols());
  if (template_.num_points > 0 && n != template_.num_points)
    throw FolderError(400, std::to_string(n) + " points for " + name + ", the template (" + template_.source +
                               ") has " + std::to_string(template_.num_points));
  if (n < 1 || n > 10000) throw FolderError(400, std::to_string(n) + " points: a template has 1 to 10000");
  // The size aam-build will see: the decoded image (EXIF orientation applied), once per image.
  cv::Mat image;
  try {
    image = aam::ReadImage(path_ + "/" + name, cv::IMREAD_GRAYSCALE);
  } catch (const Error& e) {
    throw FolderError(400, e.what());
  }
  entry.width = image.cols;
  entry.height = image.rows;
  for (int i = 0; i < n; ++i) {
    const double x = points(0, i), y = points(1, i);
    if (!(std::isfinite(x) && std::isfinite(y) && x >= 0 && y >= 0 && x <= entry.width && y <= entry.height))
      throw FolderError(400, "point " + std::to_string(i) + " (" + std::to_string(x) + ", " + std::to_string(y) +
                                 ") lies outside the " + ImageSizeText(entry.width, entry.height) + " image " + name);
  }

  std::vector<std::string> temporaries;
  auto cleanup = [&] {
    for (const std::string& t : temporaries) ::unlink(t.c_str());
  };
  try {
    LandmarkTemplate defined = template_;
    const bool defines_template = template_.num_points == 0 || template_unsaved_;
    if (defines_template) {
      if (template_.num_points == 0)
        defined = DefaultTemplate(n, std::string(kTemplateFileName) + " (defined by " + name + ")");
      WriteAtomically(path_, kTemplateFileName, TemplateToJson(defined), &temporaries);
    }
    Annotation a;
    a.points = points;
    a.topology = defined.topology;
    a.image_file = name;
    const Files f = FilesOf(name);
    const std::string scratch = path_ + "/." + f.asf + ".render-" + std::to_string(::getpid());
    std::string asf_text, pts_text;
    try {
      WriteAsf(scratch, a, entry.width, entry.height);
      asf_text = SlurpAndRemove(scratch);
      WritePts(scratch, points);
      pts_text = SlurpAndRemove(scratch);
    } catch (const Error& e) {
      ::unlink(scratch.c_str());
      if (::access(path_.c_str(), W_OK) != 0)
        throw FolderError(403, "cannot write in " + path_ + ": " + std::strerror(errno) + " (the folder is read-only)");
      throw FolderError(500, e.what());
    }
    WriteAtomically(path_, f.asf, asf_text, &temporaries);
    WriteAtomically(path_, f.pts, pts_text, &temporaries);
    size_t k = 0;
    if (defines_template) RenameInto(path_, temporaries[k++], kTemplateFileName);
    RenameInto(path_, temporaries[k++], f.asf);
    RenameInto(path_, temporaries[k++], f.pts);
    temporaries.clear();
    SyncDirectory(path_);
    if (defines_template) {
      template_ = defined;
      template_unsaved_ = false;
    }
  } catch (...) {
    cleanup();
    throw;
  }
  const AnnotationRead now = ReadLocked(name);
  entry.annotated = now.points.has_value();
  entry.version = now.version;
  entry.error = now.error;
  return now.version;
}

std::vector<std::pair<std::string, Shape>> AnnotatedFolder::AllAnnotated() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::pair<std::string, Shape>> all;
  for (const auto& [name, e] : images_) {
    if (!e.annotated) continue;
    AnnotationRead r = ReadLocked(name);
    if (r.points) all.emplace_back(path_ + "/" + name, *r.points);
  }
  return all;
}

}  // namespace aam::annotate
