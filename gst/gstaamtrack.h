/* aamtrack: Active Appearance Model tracking as a GStreamer video filter.
 *
 * SPDX-License-Identifier: LGPL-2.1-or-later
 */
#pragma once

#include <gst/gst.h>
#include <gst/video/gstvideofilter.h>

G_BEGIN_DECLS

/**
 * GstAamTrackInit:
 * @GST_AAM_TRACK_INIT_AUTO: multi-scale search of the whole frame
 *   (Algorithm 1 of the paper) whenever a new object must be found
 * @GST_AAM_TRACK_INIT_ROI: search only inside the boxes of upstream
 *   GstVideoRegionOfInterestMeta (e.g. facedetect's "face"); a frame
 *   without one starts nothing
 * @GST_AAM_TRACK_INIT_NONE: no frame search: start from the model's mean
 *   shape at its training size at the frame centre (refined by a local
 *   search there)
 */
typedef enum {
  GST_AAM_TRACK_INIT_AUTO = 0,
  GST_AAM_TRACK_INIT_ROI = 1,
  GST_AAM_TRACK_INIT_NONE = 2,
} GstAamTrackInit;

GType gst_aam_track_init_get_type(void);
#define GST_TYPE_AAM_TRACK_INIT (gst_aam_track_init_get_type())

/**
 * GstAamTrackSearch:
 * @GST_AAM_TRACK_SEARCH_SYNC: the search for new objects runs in the
 *   streaming thread, in the frame it is for: the output depends on the
 *   input alone (unless search-budget bounds it by time)
 * @GST_AAM_TRACK_SEARCH_ASYNC: it runs on a thread of the element over the
 *   latest frame handed to it; the streaming thread only tracks, and
 *   objects found join a few frames later
 * @GST_AAM_TRACK_SEARCH_AUTO: async for a live upstream (the latency
 *   query's live flag), sync otherwise
 */
typedef enum {
  GST_AAM_TRACK_SEARCH_SYNC = 0,
  GST_AAM_TRACK_SEARCH_ASYNC = 1,
  GST_AAM_TRACK_SEARCH_AUTO = 2,
} GstAamTrackSearch;

GType gst_aam_track_search_get_type(void);
#define GST_TYPE_AAM_TRACK_SEARCH (gst_aam_track_search_get_type())

#define GST_TYPE_AAM_TRACK (gst_aam_track_get_type())
G_DECLARE_FINAL_TYPE(GstAamTrack, gst_aam_track, GST, AAM_TRACK, GstVideoFilter)

GST_ELEMENT_REGISTER_DECLARE(aamtrack);

G_END_DECLS
