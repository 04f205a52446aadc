/* GstAamFitMeta: the fits of an Active Appearance Model on a video frame.
 *
 * Installed as <gstaammeta.h> (pkg-config: gstaammeta-1.0). The `aamtrack`
 * element attaches one GstAamFitMeta to every buffer it processes, holding
 * all the objects of that frame (possibly none), so a consumer needs one
 * lookup per buffer and an empty frame is told apart from an unprocessed one.
 *
 * Coordinates are in pixels of the frame the meta is attached to: x right,
 * y down, integer values at pixel centres (the OpenCV convention: (0, 0) is
 * the centre of the top-left pixel, the frame spans [-0.5, width - 0.5]).
 * The meta is
 * registered with the tags "video", "size" and "orientation": elements that
 * crop or rotate without knowing it drop it, and scalers such as
 * `videoscale` rescale it through the "gst-video-scale" transform.
 *
 * SPDX-License-Identifier: LGPL-2.1-or-later
 */
#ifndef GST_AAM_META_H
#define GST_AAM_META_H

#include <gst/gst.h>

G_BEGIN_DECLS

/**
 * GstAamFitState:
 * @GST_AAM_FIT_STATE_INITIALISED: found in this frame by a search (Algorithm
 *   1 of the paper, or from a detector's box)
 * @GST_AAM_FIT_STATE_TRACKING: carried over from the previous frame
 * @GST_AAM_FIT_STATE_LOST: lost in this frame; the fields hold its last fit
 */
typedef enum {
  GST_AAM_FIT_STATE_INITIALISED = 0,
  GST_AAM_FIT_STATE_TRACKING = 1,
  GST_AAM_FIT_STATE_LOST = 2,
} GstAamFitState;

/**
 * GstAamFitObject:
 * @id: track id, stable while the object is tracked
 * @state: see #GstAamFitState
 * @n_points: number of landmarks (the model's point count)
 * @points: (array length=n_points): 2 * @n_points floats: x0, y0, x1, y1, ...
 *   in frame pixels; from bindings use gst_aam_fit_object_get_points() (the
 *   array annotation, half the length, only keeps bindings from writing the
 *   pointer)
 * @scale: scale of the similarity image_from_model (model frame -> pixels)
 * @rotation: its rotation, radians (counter-clockwise in model axes)
 * @tx: its translation x, pixels
 * @ty: its translation y, pixels
 * @n_params: number of combined appearance parameters
 * @params: (array length=n_params): the combined parameters c (Eq. (5)-(8) of the paper);
 *   from bindings use gst_aam_fit_object_get_params()
 * @error: fit error E / m at the finest level fitted
 * @error_threshold: the quality threshold @error was tested against
 * @iterations: total search iterations over all pyramid levels
 * @converged: TRUE when the search stopped because E stopped decreasing
 * @visible_fraction: fraction of the object's texture samples the fit saw,
 *   in [0, 1]: with aamtrack robust=true the samples of the cells it did not
 *   find occluded, otherwise those inside the frame
 * @point_visible: (array length=n_points): per landmark, 1 when visible, 0
 *   when flagged occluded (only robust=true flags any); @n_points bytes,
 *   stored in the allocation of @points (never freed on its own); from
 *   bindings use gst_aam_fit_object_get_point_visible()
 *
 * One fitted object. Owned by its #GstAamFitMeta. C reads every field;
 * the counts and arrays (@n_points, @points, @n_params, @params,
 * @point_visible) are in private sections for bindings, which read them
 * through the getters as arrays and so can neither misread nor resize them.
 * It is also a boxed type (gst_aam_fit_object_get_type()): a boxed copy owns
 * copies of @points, @point_visible and @params, so a binding that copies it
 * (Python does, for a transfer-none return) keeps valid data after the
 * buffer is gone; writing the fields of such a copy does not change the
 * meta.
 *
 * @visible_fraction and @point_visible were added after the other fields,
 * at the end of the struct, so the offsets of the older fields are
 * unchanged; the struct's size grew, so C code built against an older
 * header that indexes @objects of #GstAamFitMeta directly needs a rebuild
 * (gst_aam_fit_meta_get_object() is unaffected).
 */
typedef struct {
  guint id;
  GstAamFitState state;
  /*< private >*/
  guint n_points;
  gfloat *points;
  /*< public >*/
  gdouble scale;
  gdouble rotation;
  gdouble tx;
  gdouble ty;
  /*< private >*/
  guint n_params;
  gdouble *params;
  /*< public >*/
  gdouble error;
  gdouble error_threshold;
  guint iterations;
  gboolean converged;
  gdouble visible_fraction;
  /*< private >*/
  guint8 *point_visible;
} GstAamFitObject;

/**
 * GstAamFitSearch:
 * @GST_AAM_FIT_SEARCH_NONE: only tracked: no search for new objects was
 *   wanted (the objects wanted are tracked)
 * @GST_AAM_FIT_SEARCH_SEARCHED: searched for new objects in this frame
 *   (search=async: the frame was handed to the search thread, whose finds
 *   appear as initialised objects of a later frame)
 * @GST_AAM_FIT_SEARCH_TRUNCATED: search=sync with a search-budget: searched,
 *   but the budget ran out first; the search resumes in the next frame
 * @GST_AAM_FIT_SEARCH_SKIPPED: a search was wanted, but this frame was not
 *   searched (search=async: the search thread was busy with an earlier
 *   frame; search=sync: no budget left after tracking)
 *
 * What a frame got besides tracking the objects it already had.
 */
typedef enum {
  GST_AAM_FIT_SEARCH_NONE = 0,
  GST_AAM_FIT_SEARCH_SEARCHED = 1,
  GST_AAM_FIT_SEARCH_TRUNCATED = 2,
  GST_AAM_FIT_SEARCH_SKIPPED = 3,
} GstAamFitSearch;

/**
 * GstAamFitMeta:
 * @meta: parent #GstMeta
 * @width: width of the frame the coordinates refer to, pixels
 * @height: height of that frame
 * @n_objects: number of entries in @objects (0 = processed, nothing found)
 * @objects: (array length=n_objects): the objects: tracked ones first, then
 *   those lost in this frame; from bindings use gst_aam_fit_meta_get_object()
 * @triangles: (nullable): the model's triangulation as guint32 triples of
 *   point indices (native endian), shared by all buffers of a stream; see
 *   gst_aam_fit_meta_get_triangles()
 * @search: whether this frame was only tracked, searched, or skipped by the
 *   search for new objects
 *
 * The fits of one frame. C reads the fields; @n_objects, @objects and
 * @triangles are private to bindings. From bindings (GObject-Introspection namespace
 * GstAam), get it with gst_aam_buffer_get_fit_meta() and read the objects
 * with gst_aam_fit_meta_get_n_objects() and gst_aam_fit_meta_get_object().
 */
typedef struct {
  GstMeta meta;

  guint width;
  guint height;
  /*< private >*/
  guint n_objects;
  GstAamFitObject *objects;
  GBytes *triangles;

  /*< public >*/
  GstAamFitSearch search;

  /*< private >*/
  guint n_allocated;
  gpointer _gst_reserved[GST_PADDING - 1];
} GstAamFitMeta;

GType gst_aam_fit_meta_api_get_type (void);
#define GST_AAM_FIT_META_API_TYPE (gst_aam_fit_meta_api_get_type ())

const GstMetaInfo *gst_aam_fit_meta_get_info (void);
#define GST_AAM_FIT_META_INFO (gst_aam_fit_meta_get_info ())

/**
 * gst_buffer_get_aam_fit_meta:
 * @b: a #GstBuffer
 *
 * Returns: (transfer none) (nullable): the buffer's #GstAamFitMeta
 */
#define gst_buffer_get_aam_fit_meta(b) \
  ((GstAamFitMeta *) gst_buffer_get_meta ((b), GST_AAM_FIT_META_API_TYPE))

/**
 * gst_aam_buffer_get_fit_meta:
 * @buffer: a #GstBuffer
 *
 * The function form of gst_buffer_get_aam_fit_meta(), for bindings.
 *
 * Returns: (transfer none) (nullable): the buffer's #GstAamFitMeta, valid
 *   while @buffer is, or %NULL when the buffer carries none
 */
GstAamFitMeta *gst_aam_buffer_get_fit_meta (GstBuffer * buffer);

/**
 * gst_buffer_add_aam_fit_meta:
 * @buffer: a writable #GstBuffer
 * @width: frame width the coordinates will refer to
 * @height: frame height
 * @triangles: (nullable) (transfer none): guint32 triples of point indices;
 *   the meta takes a reference
 *
 * Returns: (transfer none): a meta with no objects
 */
GstAamFitMeta *gst_buffer_add_aam_fit_meta (GstBuffer * buffer, guint width,
    guint height, GBytes * triangles);

/**
 * gst_aam_fit_meta_add_object: (skip)
 * @meta: a #GstAamFitMeta
 * @id: track id
 * @state: object state
 * @n_points: landmark count
 * @points: (nullable) (array): 2 * @n_points coordinates, copied; NULL
 *   leaves zeros
 * @n_params: parameter count
 * @params: (nullable) (array length=n_params): @n_params values, copied;
 *   NULL leaves zeros
 *
 * Appends an object; the other fields are zero (but for scale 1,
 * visible_fraction 1 and every point visible) and the caller fills them.
 *
 * Returns: (transfer none): the new object, valid until the next call to
 *   this function on @meta or until the meta is freed
 */
GstAamFitObject *gst_aam_fit_meta_add_object (GstAamFitMeta * meta, guint id,
    GstAamFitState state, guint n_points, const gfloat * points,
    guint n_params, const gdouble * params);

/**
 * gst_aam_fit_meta_append_object:
 * @meta: a #GstAamFitMeta
 * @id: track id
 * @state: object state
 * @coords: (nullable) (array length=n_coords): x0, y0, x1, y1, ... copied
 * @n_coords: number of values in @coords: twice the landmark count
 * @params: (nullable) (array length=n_params): the parameters, copied
 * @n_params: number of values in @params
 *
 * gst_aam_fit_meta_add_object() for bindings: the counts are the arrays'
 * own lengths, so a binding cannot make it read past them.
 *
 * Returns: (transfer none) (nullable): the new object, valid until the next
 *   object is added to @meta or the meta is freed; %NULL when @n_coords is
 *   odd
 */
GstAamFitObject *gst_aam_fit_meta_append_object (GstAamFitMeta * meta,
    guint id, GstAamFitState state, const gfloat * coords, guint n_coords,
    const gdouble * params, guint n_params);

/**
 * gst_aam_fit_meta_get_triangles: (skip)
 * @meta: a #GstAamFitMeta
 * @n_triangles: (out): number of triangles (0 when the meta carries none)
 *
 * From bindings use gst_aam_fit_meta_get_triangle_indices().
 *
 * Returns: (transfer none) (nullable): 3 * @n_triangles point indices
 */
const guint32 *gst_aam_fit_meta_get_triangles (const GstAamFitMeta * meta,
    guint * n_triangles);

/**
 * gst_aam_fit_meta_get_triangle_indices:
 * @meta: a #GstAamFitMeta
 * @n_indices: (out): number of indices, 3 * the number of triangles (0
 *   when the meta carries none)
 *
 * The model's triangulation as a flat array: triangle t is the points
 * [3 t], [3 t + 1], [3 t + 2].
 *
 * Returns: (transfer none) (array length=n_indices) (nullable): the point
 *   indices, owned by @meta
 */
const guint32 *gst_aam_fit_meta_get_triangle_indices (const GstAamFitMeta *
    meta, guint * n_indices);

/**
 * gst_aam_fit_meta_get_width:
 * @meta: a #GstAamFitMeta
 *
 * Returns: the width of the frame the coordinates refer to, pixels
 */
guint gst_aam_fit_meta_get_width (const GstAamFitMeta * meta);

/**
 * gst_aam_fit_meta_get_search:
 * @meta: a #GstAamFitMeta
 *
 * Returns: whether the frame was only tracked, searched, or skipped by the
 *   search for new objects
 */
GstAamFitSearch gst_aam_fit_meta_get_search (const GstAamFitMeta * meta);

/**
 * gst_aam_fit_meta_get_height:
 * @meta: a #GstAamFitMeta
 *
 * Returns: the height of the frame the coordinates refer to, pixels
 */
guint gst_aam_fit_meta_get_height (const GstAamFitMeta * meta);

/**
 * gst_aam_fit_meta_get_n_objects:
 * @meta: a #GstAamFitMeta
 *
 * Returns: the number of objects, lost ones included (0: the frame was
 *   processed and nothing was found)
 */
guint gst_aam_fit_meta_get_n_objects (const GstAamFitMeta * meta);

/**
 * gst_aam_fit_meta_get_object:
 * @meta: a #GstAamFitMeta
 * @index: 0 to gst_aam_fit_meta_get_n_objects() - 1; tracked objects come
 *   first, then those lost in this frame
 *
 * Returns: (transfer none) (nullable): the object, owned by @meta, or %NULL
 *   when @index is out of range
 */
GstAamFitObject *gst_aam_fit_meta_get_object (GstAamFitMeta * meta,
    guint index);

/**
 * gst_aam_fit_meta_get_n_lost:
 * @meta: a #GstAamFitMeta
 *
 * Returns: the number of objects in state %GST_AAM_FIT_STATE_LOST (lost in
 *   this frame; their fields hold the last fit)
 */
guint gst_aam_fit_meta_get_n_lost (const GstAamFitMeta * meta);

/**
 * gst_aam_fit_object_get_type:
 *
 * Returns: the boxed #GType of #GstAamFitObject (copy: deep, free: frees
 *   the arrays too)
 */
GType gst_aam_fit_object_get_type (void);
#define GST_AAM_TYPE_FIT_OBJECT (gst_aam_fit_object_get_type ())

/**
 * gst_aam_fit_object_copy:
 * @object: a #GstAamFitObject
 *
 * Returns: (transfer full): a deep copy, freed with gst_aam_fit_object_free()
 */
GstAamFitObject *gst_aam_fit_object_copy (const GstAamFitObject * object);

/**
 * gst_aam_fit_object_free:
 * @object: (transfer full) (nullable): a copy made by
 *   gst_aam_fit_object_copy(); never an object owned by a #GstAamFitMeta
 */
void gst_aam_fit_object_free (GstAamFitObject * object);

/**
 * gst_aam_fit_object_get_id:
 * @object: a #GstAamFitObject
 *
 * Returns: the track id
 */
guint gst_aam_fit_object_get_id (const GstAamFitObject * object);

/**
 * gst_aam_fit_object_get_state:
 * @object: a #GstAamFitObject
 *
 * Returns: the state; gst_aam_fit_state_get_name() names it
 */
GstAamFitState gst_aam_fit_object_get_state (const GstAamFitObject * object);

/**
 * gst_aam_fit_object_get_points:
 * @object: a #GstAamFitObject
 * @n_coords: (out): number of values, 2 * the number of landmarks
 *
 * The landmarks in frame pixels, interleaved: x0, y0, x1, y1, ...
 *
 * Returns: (transfer none) (array length=n_coords) (nullable): the
 *   coordinates, owned by @object
 */
const gfloat *gst_aam_fit_object_get_points (const GstAamFitObject * object,
    guint * n_coords);

/**
 * gst_aam_fit_object_get_n_points:
 * @object: a #GstAamFitObject
 *
 * Returns: the number of landmarks
 */
guint gst_aam_fit_object_get_n_points (const GstAamFitObject * object);

/**
 * gst_aam_fit_object_get_visible_fraction:
 * @object: a #GstAamFitObject
 *
 * Returns: the fraction of the object's texture samples the fit saw, in
 *   [0, 1]: under aamtrack robust=true those of the cells not found
 *   occluded, otherwise those inside the frame
 */
gdouble gst_aam_fit_object_get_visible_fraction (const GstAamFitObject *
    object);

/**
 * gst_aam_fit_object_get_point_visible:
 * @object: a #GstAamFitObject
 * @n_points: (out): number of flags, the number of landmarks
 *
 * Per landmark, in the order of gst_aam_fit_object_get_points(): 1 when
 * the landmark is visible, 0 when the fit flagged it occluded (aamtrack
 * robust=true; without it every flag is 1).
 *
 * Returns: (transfer none) (array length=n_points) (nullable): the flags,
 *   owned by @object
 */
const guint8 *gst_aam_fit_object_get_point_visible (const GstAamFitObject *
    object, guint * n_points);

/**
 * gst_aam_fit_object_get_params:
 * @object: a #GstAamFitObject
 * @n_params: (out): number of combined appearance parameters
 *
 * Returns: (transfer none) (array length=n_params) (nullable): the combined
 *   parameters c, owned by @object
 */
const gdouble *gst_aam_fit_object_get_params (const GstAamFitObject * object,
    guint * n_params);

/**
 * gst_aam_fit_object_get_pose:
 * @object: a #GstAamFitObject
 * @scale: (out) (optional): scale of the similarity image_from_model
 * @rotation: (out) (optional): its rotation, radians
 * @tx: (out) (optional): its translation x, pixels
 * @ty: (out) (optional): its translation y, pixels
 *
 * The pose: a model point (u, v) lands at x = tx + scale (cos(rotation) u -
 * sin(rotation) v), y = ty + scale (sin(rotation) u + cos(rotation) v).
 */
void gst_aam_fit_object_get_pose (const GstAamFitObject * object,
    gdouble * scale, gdouble * rotation, gdouble * tx, gdouble * ty);

/**
 * gst_aam_fit_object_get_error:
 * @object: a #GstAamFitObject
 * @error_threshold: (out) (optional): the threshold the error was tested
 *   against
 *
 * Returns: the fit error E / m at the finest level fitted
 */
gdouble gst_aam_fit_object_get_error (const GstAamFitObject * object,
    gdouble * error_threshold);

/**
 * gst_aam_fit_state_get_name:
 * @state: a #GstAamFitState
 *
 * Returns: "initialised", "tracking", "lost", or "unknown"
 */
const gchar *gst_aam_fit_state_get_name (GstAamFitState state);

G_END_DECLS

#endif /* GST_AAM_META_H */
