// Output serialisation for aamtrack: tracker results -> GstAamFitMeta, the
// GstVideoRegionOfInterestMeta per visible object, the "aam/fit" structure
// (ROI parameter and bus-message entry) and its JSON form (aam-track's
// lines). Every field name of those outputs is written here and only here.
// Internal to the plugin and aam-track.
#pragma once

#include <gst/gst.h>
#include <gstaammeta.h>

#include <string>
#include <string_view>
#include <vector>

#include "aam/shape.h"
#include "aam/tracker.h"

namespace aam::gst {

inline constexpr char kRoiType[] = "aam";
inline constexpr char kFitStructureName[] = "aam/fit";
inline constexpr char kMessageName[] = "aamtrack";

// Bounding box of an object's landmarks in frame pixels (a zero box for an
// object without points): the ROI meta covers the pixels it touches,
// aamoverlay draws and clips with it.
Box PointsBox(const GstAamFitObject& o);

// Removes the metas a previous aamtrack attached to `buffer` (its
// GstAamFitMeta and "aam" ROI metas), so a buffer run through the element
// twice carries one set. Precondition: `buffer` is writable.
void RemoveFitMetas(GstBuffer* buffer);

// Attaches one GstAamFitMeta holding `objects` (frame of width x height,
// the stream's `triangles`, a reference taken) and one "aam" ROI meta with
// an "aam/fit" parameter per object not lost. `scratch` is reused for the
// points so a steady stream does not allocate for them. Returns the meta
// (owned by the buffer). Precondition: `buffer` is writable.
GstAamFitMeta* AttachFits(GstBuffer* buffer, guint width, guint height,
                          GBytes* triangles,
                          const std::vector<TrackedObject>& objects,
                          std::vector<float>& scratch);

// One object as an "aam/fit" structure: id, state, error, converged,
// iterations, frame-width, frame-height and points (flat x0, y0, x1, y1, ...
// array of doubles, frame pixels). Caller owns the result.
GstStructure* FitStructure(const GstAamFitObject& o, guint frame_width,
                           guint frame_height);

// Sets the field "objects" of `s` to a list of the FitStructure()s of every
// object of `meta`, in the meta's order (lost ones included).
void SetObjects(GstStructure* s, const GstAamFitMeta& meta);

// The element message's structure: "aamtrack" with timestamp (the PTS),
// stream-time and running-time (of `segment`, a TIME segment), duration
// and "objects" as SetObjects(). Caller owns the result.
GstStructure* TrackMessageStructure(const GstAamFitMeta& meta,
                                    GstBuffer* buffer,
                                    const GstSegment& segment);

// The "objects" list of `s` (as SetObjects() makes it, e.g. a message
// structure) as JSON: [{"id": k, "state": s, "error": e, "points": [[x, y],
// ...]}, ...], error with 6 significant digits, points with 3 decimals,
// non-finite numbers as null; "[]" without the field.
std::string ObjectsJson(const GstStructure* s);

// Appends `text` as a JSON string literal: quotes, backslashes and control
// characters escaped, and every invalid UTF-8 sequence replaced by U+FFFD,
// so the result is valid UTF-8 JSON whatever bytes `text` holds. An
// embedded NUL byte counts as invalid (g_utf8_make_valid's rule).
void AppendJsonString(std::string& out, std::string_view text);

}  // namespace aam::gst
