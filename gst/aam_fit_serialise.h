// Output serialisation for aamtrack: tracker results -> GstAamFitMeta, the
// GstVideoRegionOfInterestMeta per visible object, the "aam/fit" structure
// (ROI parameter and bus-message entry) and its JSON form (aam-track's
// lines). Every field name of those outputs is written here and only here.
// Internal to the plugin and aam-track.
#pragma once

#include <gst/gst.h>
#include <gst/video/video.h>
#include <gstaammeta.h>

#include <string>
#include <string_view>
#include <vector>

#include "aam/shape.h"
#include "aam/tracker.h"

namespace aam::gst {

inline constexpr char kFitStructureName[] = "aam/fit";
inline constexpr char kMessageName[] = "aamtrack";

// Bounding box of an object's landmarks in frame pixels (a zero box for an
// object without points): the ROI meta covers the pixels it touches,
// aamoverlay draws and clips with it.
Box PointsBox(const GstAamFitObject& o);

// True for a ROI meta an aamtrack attached (it carries an "aam/fit"
// parameter), whatever its roi-type (the model's class name).
bool IsOwnRoi(GstVideoRegionOfInterestMeta* roi);

// Removes the metas a previous aamtrack attached to `buffer` (its
// GstAamFitMeta and its ROI metas), so a buffer run through the element
// twice carries one set. Precondition: `buffer` is writable.
void RemoveFitMetas(GstBuffer* buffer);

// Per track, the id of the upstream ROI (detector box) that started it.
struct TrackParent {
  int track_id = 0;
  int parent_id = -1;
};

// What the outputs say beyond the fits themselves: the model's class name
// (the ROI type and the message's "class") and the tracks' parents.
struct FitLabels {
  GQuark roi_type = 0;
  std::vector<TrackParent> parents;
  // The parent of track `id`, -1 when it has none.
  int ParentOf(guint id) const;
};

// Attaches one GstAamFitMeta holding `objects` (frame of width x height,
// the stream's `triangles`, a reference taken) and, per object not lost,
// one ROI meta of type labels.roi_type (the model's class name) whose id is
// the track id, parent_id the upstream box that started it (else -1), with
// an "aam/fit" parameter. `scratch` is reused for the points so a
// steady stream does not allocate for them. Returns the meta (owned by the
// buffer). Precondition: `buffer` is writable.
GstAamFitMeta* AttachFits(GstBuffer* buffer, guint width, guint height,
                          GBytes* triangles,
                          const std::vector<TrackedObject>& objects,
                          const FitLabels& labels, std::vector<float>& scratch);

// One object as an "aam/fit" structure: id, state, error, converged,
// iterations, frame-width, frame-height, parent-id (the upstream ROI id
// that started the track, -1 for none), the pose (scale, rotation, tx, ty
// as in GstAamFitObject), points (flat x0, y0, x1, y1, ... array of
// doubles, frame pixels), params (the combined parameters c, doubles),
// visible-fraction (double, GstAamFitObject.visible_fraction) and
// point-visible (array of uints, one per landmark: 1 visible, 0 flagged
// occluded). Caller owns the result.
GstStructure* FitStructure(const GstAamFitObject& o, guint frame_width,
                           guint frame_height, int parent_id);

// Sets the field "objects" of `s` to a list of the FitStructure()s of every
// object of `meta`, in the meta's order (lost ones included), parents
// from `labels` (none without).
void SetObjects(GstStructure* s, const GstAamFitMeta& meta,
                const FitLabels* labels = nullptr);

// The name of a frame's search activity in messages and JSON: "tracked"
// (no search wanted), "searched", "truncated" or "skipped".
const char* FitSearchName(GstAamFitSearch s);

// The element message's structure: "aamtrack" with timestamp (the PTS),
// class (the model's class name, `meta`'s ROI type), search
// (FitSearchName(meta.search)), triangles (the
// mesh: flat v0, v1, v2, ... array of point indices),
// stream-time and running-time (of `segment`, a TIME segment), duration
// and "objects" as SetObjects(). Caller owns the result.
GstStructure* TrackMessageStructure(const GstAamFitMeta& meta,
                                    GstBuffer* buffer,
                                    const GstSegment& segment,
                                    const FitLabels& labels);

// The "objects" list of `s` (as SetObjects() makes it, e.g. a message
// structure) as JSON: [{"id": k, "state": s, "error": e,
// "visible_fraction": f, "points": [[x, y], ...], "visible": [1, 0, ...]},
// ...], error and visible_fraction with 6 significant digits, points with 3
// decimals, visible one 0/1 per landmark, non-finite numbers as null; "[]"
// without the field.
std::string ObjectsJson(const GstStructure* s);

// Appends `text` as a JSON string literal: quotes, backslashes and control
// characters escaped, and every invalid UTF-8 sequence replaced by U+FFFD,
// so the result is valid UTF-8 JSON whatever bytes `text` holds. An
// embedded NUL byte counts as invalid (g_utf8_make_valid's rule).
void AppendJsonString(std::string& out, std::string_view text);

}  // namespace aam::gst
