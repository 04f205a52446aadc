// The annotated folder behind aam-annotate's web server: its images, its
// landmark template, and each image's annotation read and written
// atomically with a version that detects concurrent edits. No HTTP here:
// the server (server.cc) is a thin JSON layer over this class.
#pragma once

#include <cstdint>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "aam/annotation_io.h"
#include "aam/shape.h"

namespace aam::annotate {

// The landmarks every image of a folder has: defined once per folder, from
// a template file (aam-template.json), an existing .asf or .pts, or the
// first annotation saved.
struct LandmarkTemplate {
  struct Path {
    std::vector<int> points;  // landmark indices in drawing order
    bool closed = true;
  };
  int num_points = 0;               // 0: not defined yet
  std::vector<std::string> names;   // empty, or one per landmark
  std::vector<Path> paths;          // every landmark in exactly one path
  std::vector<int> outline;         // the landmarks on the outer contour (may be empty)
  std::vector<std::pair<int, int>> mirror;  // left/right pairs
  std::string source;               // where it came from, for the page and messages
  bool paths_known = true;          // false for a .pts or a model: one path by convention, not drawn

  // The .asf connectivity: from the .asf it was read from, else built from
  // the paths (open paths flagged kPointOpenPath, landmarks off a non-empty
  // outline flagged kPointInner).
  std::vector<LandmarkInfo> topology;

  // Throws aam::Error naming `where` for an inconsistent template (indices
  // out of range or repeated, names of the wrong count, ...).
  void Validate(const std::string& where) const;
};

// Parses an aam-template.json text (see README "Annotating your own
// images"); throws aam::Error naming `where` and the fault.
LandmarkTemplate ParseTemplateJson(const std::string& text, const std::string& where);
// The JSON of a template, as ParseTemplateJson reads it.
std::string TemplateToJson(const LandmarkTemplate& t);
// A template from an existing .asf (paths, outline and topology) or .pts
// (point count only: one closed path). Throws aam::Error.
LandmarkTemplate TemplateFromAnnotationFile(const std::string& path, int image_width, int image_height);
// n landmarks on one closed path.
LandmarkTemplate DefaultTemplate(int num_points, const std::string& source);

// What the folder holds for one image.
struct ImageEntry {
  std::string name;    // file name inside the folder (no '/')
  int width = 0;       // from the file's header
  int height = 0;
  bool annotated = false;
  std::string version;  // of its annotation files; "none" when it has none
  std::string error;    // why its annotation cannot be read (then it is never overwritten)
};

// The result of reading one image's annotation.
struct AnnotationRead {
  std::optional<Shape> points;  // pixels; none when not annotated or unreadable
  std::string version;
  std::string error;
};

// An error with an HTTP-like status the server passes on.
class FolderError : public std::runtime_error {
 public:
  FolderError(int status, const std::string& what) : std::runtime_error(what), status_(status) {}
  int status() const { return status_; }

 private:
  int status_;
};

// Thread safety: all public members may be called from any thread; they
// serialise on one mutex, so a version check and the write it guards are
// one step (two tabs saving the same image cannot both win).
class AnnotatedFolder {
 public:
  // `folder` must be a directory; `template_path` (optional) a .json, .asf
  // or .pts. Throws aam::Error naming what is wrong.
  AnnotatedFolder(const std::string& folder, const std::string& template_path);

  const std::string& path() const { return path_; }  // canonical
  bool writable() const { return writable_; }
  std::vector<std::string> warnings() const;
  LandmarkTemplate landmark_template() const;

  // Takes `t` as the folder's template when it has none yet (e.g. the
  // seed model's point count); it is written to aam-template.json with the
  // first save. Returns whether it was taken.
  bool AdoptTemplateIfUndefined(const LandmarkTemplate& t);

  // Rescans the folder (new frames, files changed by another program).
  void Rescan();
  std::vector<ImageEntry> Images() const;
  // The absolute path of a listed image; FolderError(404) for any other
  // name (only listed names are ever opened).
  std::string ImagePath(const std::string& name) const;

  AnnotationRead Read(const std::string& name) const;

  // Writes NAME.asf and NAME.pts beside the image, each atomically (a
  // temporary file in the folder, fsync, rename). `base_version` must be
  // the version the caller read: else FolderError(409) and nothing is
  // written. Also 409 when the existing annotation cannot be read, 400 for
  // points of the wrong count or outside the image, 403/500 when the folder
  // cannot be written. The first save in a folder without a template
  // defines it (NUM points on one closed path, written to
  // aam-template.json). Returns the new version.
  std::string Write(const std::string& name, const Shape& points, const std::string& base_version);

  // Every readable annotation, as (absolute image path, points).
  std::vector<std::pair<std::string, Shape>> AllAnnotated() const;

 private:
  struct Files {
    std::string image, asf, pts;
  };
  Files FilesOf(const std::string& name) const;
  AnnotationRead ReadLocked(const std::string& name) const;
  void ScanLocked();
  void LoadTemplateLocked(const std::string& template_path);

  mutable std::mutex mutex_;
  std::string path_;
  bool writable_ = false;
  LandmarkTemplate template_;
  bool template_unsaved_ = false;  // adopted, not yet in aam-template.json
  std::map<std::string, ImageEntry> images_;
  std::set<std::string> stem_clashes_;  // images sharing a stem (a.jpg, a.png): never written
  std::vector<std::string> warnings_;
  std::vector<std::string> scan_warnings_;
};

// Writes DIR/NAME through a temporary file in DIR (fsync, rename): NAME is
// complete or untouched. Throws FolderError (403 read-only, 500 other).
void WriteFileAtomically(const std::string& dir, const std::string& name, const std::string& bytes);

// The file name every template is looked for under, in the folder.
inline constexpr const char* kTemplateFileName = "aam-template.json";

}  // namespace aam::annotate
