/* GstAamFitMeta: registration, memory and transforms.
 *
 * SPDX-License-Identifier: LGPL-2.1-or-later
 */
#include "gstaammeta.h"

#include <math.h>
#include <string.h>

#include <gst/video/video.h>

/* The coordinates and the visibility flags of `n_points` landmarks share
 * one allocation, 2 n floats then n bytes (so a meta costs no more
 * allocations than before the flags): @point_visible is never freed on its
 * own. Every point starts visible. */
static void
fit_object_alloc_points (GstAamFitObject * object, guint n_points)
{
  const gsize coords = 2 * (gsize) n_points * sizeof (gfloat);

  object->n_points = n_points;
  object->points = g_malloc0_n (n_points, 2 * sizeof (gfloat) + 1);
  object->point_visible = NULL;
  if (object->points != NULL) {
    object->point_visible = (guint8 *) object->points + coords;
    memset (object->point_visible, 1, n_points);
  }
}

static void
fit_object_clear (GstAamFitObject * object)
{
  g_free (object->points);
  g_free (object->params);
  memset (object, 0, sizeof (*object));
}

static gboolean
gst_aam_fit_meta_init (GstMeta * meta, gpointer params, GstBuffer * buffer)
{
  GstAamFitMeta *fit = (GstAamFitMeta *) meta;

  (void) params;
  (void) buffer;
  /* The GstMeta header is set by the core; everything after it is ours and
   * arrives uninitialised. */
  fit->width = 0;
  fit->height = 0;
  fit->n_objects = 0;
  fit->objects = NULL;
  fit->triangles = NULL;
  fit->search = GST_AAM_FIT_SEARCH_NONE;
  fit->n_allocated = 0;
  memset (fit->_gst_reserved, 0, sizeof (fit->_gst_reserved));
  return TRUE;
}

static void
gst_aam_fit_meta_free (GstMeta * meta, GstBuffer * buffer)
{
  GstAamFitMeta *fit = (GstAamFitMeta *) meta;
  guint i;

  (void) buffer;
  for (i = 0; i < fit->n_objects; i++)
    fit_object_clear (&fit->objects[i]);
  g_free (fit->objects);
  fit->objects = NULL;
  fit->n_objects = fit->n_allocated = 0;
  g_clear_pointer (&fit->triangles, g_bytes_unref);
}

/* Copies every object of `src` into `dest`, rescaling coordinates by
 * (sx, sy). Integer coordinates are pixel centres, so the frame edges
 * -0.5 and w - 0.5 must map onto each other: x' = sx (x + 0.5) - 0.5 (a 2x
 * upscale sends x to 2 x + 0.5). A similarity only stays a similarity under
 * a uniform scale; for sx != sy the pose scale takes the geometric mean,
 * exact for the uniform case and the best single factor otherwise. */
static void
copy_objects (GstAamFitMeta * dest, const GstAamFitMeta * src, gdouble sx,
    gdouble sy)
{
  guint i, k;

  for (i = 0; i < src->n_objects; i++) {
    const GstAamFitObject *in = &src->objects[i];
    GstAamFitObject *out = gst_aam_fit_meta_add_object (dest, in->id,
        in->state, in->n_points, in->points, in->n_params, in->params);

    for (k = 0; k < out->n_points; k++) {
      out->points[2 * k] = (gfloat) (sx * (in->points[2 * k] + 0.5) - 0.5);
      out->points[2 * k + 1] =
          (gfloat) (sy * (in->points[2 * k + 1] + 0.5) - 0.5);
    }
    out->scale = in->scale * sqrt (sx * sy);
    out->rotation = in->rotation;
    out->tx = sx * (in->tx + 0.5) - 0.5;
    out->ty = sy * (in->ty + 0.5) - 0.5;
    out->error = in->error;
    out->error_threshold = in->error_threshold;
    out->iterations = in->iterations;
    out->converged = in->converged;
    out->visible_fraction = in->visible_fraction;
    if (in->point_visible != NULL && out->point_visible != NULL)
      memcpy (out->point_visible, in->point_visible, out->n_points);
  }
}

static gboolean
gst_aam_fit_meta_transform (GstBuffer * dest, GstMeta * meta,
    GstBuffer * buffer, GQuark type, gpointer data)
{
  const GstAamFitMeta *src = (const GstAamFitMeta *) meta;
  GstAamFitMeta *out;

  (void) buffer;
  if (GST_META_TRANSFORM_IS_COPY (type)) {
    /* A region copy keeps the frame geometry, so the points stay valid. */
    out = gst_buffer_add_aam_fit_meta (dest, src->width, src->height,
        src->triangles);
    if (out == NULL)
      return FALSE;
    copy_objects (out, src, 1.0, 1.0);
    out->search = src->search;
    return TRUE;
  }

  if (GST_VIDEO_META_TRANSFORM_IS_SCALE (type)) {
    const GstVideoMetaTransform *trans = (const GstVideoMetaTransform *) data;
    gint in_w = GST_VIDEO_INFO_WIDTH (trans->in_info);
    gint in_h = GST_VIDEO_INFO_HEIGHT (trans->in_info);
    gint out_w = GST_VIDEO_INFO_WIDTH (trans->out_info);
    gint out_h = GST_VIDEO_INFO_HEIGHT (trans->out_info);

    if (in_w <= 0 || in_h <= 0 || out_w <= 0 || out_h <= 0)
      return FALSE;
    out = gst_buffer_add_aam_fit_meta (dest, (guint) out_w, (guint) out_h,
        src->triangles);
    if (out == NULL)
      return FALSE;
    copy_objects (out, src, (gdouble) out_w / in_w, (gdouble) out_h / in_h);
    out->search = src->search;
    return TRUE;
  }

  /* Any other transform (crop, rotation, ...) would invalidate the points:
   * drop the meta rather than carry wrong coordinates. */
  return FALSE;
}

GType
gst_aam_fit_meta_api_get_type (void)
{
  static GType type = 0;
  static const gchar *tags[] = {
    GST_META_TAG_VIDEO_STR, GST_META_TAG_VIDEO_SIZE_STR,
    GST_META_TAG_VIDEO_ORIENTATION_STR, NULL
  };

  if (g_once_init_enter (&type)) {
    GType t = gst_meta_api_type_register ("GstAamFitMetaAPI", tags);
    g_once_init_leave (&type, t);
  }
  return type;
}

const GstMetaInfo *
gst_aam_fit_meta_get_info (void)
{
  static const GstMetaInfo *info = NULL;

  if (g_once_init_enter ((GstMetaInfo **) & info)) {
    const GstMetaInfo *i = gst_meta_register (GST_AAM_FIT_META_API_TYPE,
        "GstAamFitMeta", sizeof (GstAamFitMeta), gst_aam_fit_meta_init,
        gst_aam_fit_meta_free, gst_aam_fit_meta_transform);
    g_once_init_leave ((GstMetaInfo **) & info, (GstMetaInfo *) i);
  }
  return info;
}

GstAamFitMeta *
gst_buffer_add_aam_fit_meta (GstBuffer * buffer, guint width, guint height,
    GBytes * triangles)
{
  GstAamFitMeta *fit;

  g_return_val_if_fail (GST_IS_BUFFER (buffer), NULL);
  g_return_val_if_fail (gst_buffer_is_writable (buffer), NULL);

  fit = (GstAamFitMeta *) gst_buffer_add_meta (buffer, GST_AAM_FIT_META_INFO,
      NULL);
  if (fit == NULL)
    return NULL;
  fit->width = width;
  fit->height = height;
  if (triangles != NULL)
    fit->triangles = g_bytes_ref (triangles);
  return fit;
}

GstAamFitObject *
gst_aam_fit_meta_add_object (GstAamFitMeta * meta, guint id,
    GstAamFitState state, guint n_points, const gfloat * points,
    guint n_params, const gdouble * params)
{
  GstAamFitObject *object;

  g_return_val_if_fail (meta != NULL, NULL);

  if (meta->n_objects == meta->n_allocated) {
    meta->n_allocated = MAX (4, 2 * meta->n_allocated);
    meta->objects = g_renew (GstAamFitObject, meta->objects,
        meta->n_allocated);
  }
  object = &meta->objects[meta->n_objects++];
  memset (object, 0, sizeof (*object));
  object->id = id;
  object->state = state;
  fit_object_alloc_points (object, n_points);
  if (points != NULL && object->points != NULL)
    memcpy (object->points, points, 2 * (gsize) n_points * sizeof (gfloat));
  object->n_params = n_params;
  object->params = g_new0 (gdouble, n_params);
  if (params != NULL)
    memcpy (object->params, params, (gsize) n_params * sizeof (gdouble));
  object->scale = 1.0;
  object->visible_fraction = 1.0;
  return object;
}

GstAamFitObject *
gst_aam_fit_meta_append_object (GstAamFitMeta * meta, guint id,
    GstAamFitState state, const gfloat * coords, guint n_coords,
    const gdouble * params, guint n_params)
{
  g_return_val_if_fail (meta != NULL, NULL);
  g_return_val_if_fail (n_coords % 2 == 0, NULL);
  return gst_aam_fit_meta_add_object (meta, id, state, n_coords / 2, coords,
      n_params, params);
}

const guint32 *
gst_aam_fit_meta_get_triangles (const GstAamFitMeta * meta,
    guint * n_triangles)
{
  gsize size = 0;
  const guint32 *data = NULL;

  g_return_val_if_fail (meta != NULL, NULL);

  if (meta->triangles != NULL)
    data = (const guint32 *) g_bytes_get_data (meta->triangles, &size);
  if (n_triangles != NULL)
    *n_triangles = (guint) (size / (3 * sizeof (guint32)));
  return size >= 3 * sizeof (guint32) ? data : NULL;
}

const gchar *
gst_aam_fit_state_get_name (GstAamFitState state)
{
  switch (state) {
    case GST_AAM_FIT_STATE_INITIALISED:
      return "initialised";
    case GST_AAM_FIT_STATE_TRACKING:
      return "tracking";
    case GST_AAM_FIT_STATE_LOST:
      return "lost";
  }
  return "unknown";
}

/* --- Function forms of the fields, for bindings (GObject-Introspection) --- */

GstAamFitMeta *
gst_aam_buffer_get_fit_meta (GstBuffer * buffer)
{
  g_return_val_if_fail (GST_IS_BUFFER (buffer), NULL);
  return gst_buffer_get_aam_fit_meta (buffer);
}

const guint32 *
gst_aam_fit_meta_get_triangle_indices (const GstAamFitMeta * meta,
    guint * n_indices)
{
  guint n_triangles = 0;
  const guint32 *data;

  g_return_val_if_fail (meta != NULL, NULL);
  data = gst_aam_fit_meta_get_triangles (meta, &n_triangles);
  if (n_indices != NULL)
    *n_indices = 3 * n_triangles;
  return data;
}

guint
gst_aam_fit_meta_get_width (const GstAamFitMeta * meta)
{
  g_return_val_if_fail (meta != NULL, 0);
  return meta->width;
}

GstAamFitSearch
gst_aam_fit_meta_get_search (const GstAamFitMeta * meta)
{
  g_return_val_if_fail (meta != NULL, GST_AAM_FIT_SEARCH_NONE);
  return meta->search;
}

guint
gst_aam_fit_meta_get_height (const GstAamFitMeta * meta)
{
  g_return_val_if_fail (meta != NULL, 0);
  return meta->height;
}

guint
gst_aam_fit_meta_get_n_objects (const GstAamFitMeta * meta)
{
  g_return_val_if_fail (meta != NULL, 0);
  return meta->n_objects;
}

GstAamFitObject *
gst_aam_fit_meta_get_object (GstAamFitMeta * meta, guint index)
{
  g_return_val_if_fail (meta != NULL, NULL);
  if (index >= meta->n_objects)
    return NULL;
  return &meta->objects[index];
}

guint
gst_aam_fit_meta_get_n_lost (const GstAamFitMeta * meta)
{
  guint i, n = 0;

  g_return_val_if_fail (meta != NULL, 0);
  for (i = 0; i < meta->n_objects; i++)
    if (meta->objects[i].state == GST_AAM_FIT_STATE_LOST)
      n++;
  return n;
}

GstAamFitObject *
gst_aam_fit_object_copy (const GstAamFitObject * object)
{
  GstAamFitObject *copy;

  g_return_val_if_fail (object != NULL, NULL);
  copy = g_new (GstAamFitObject, 1);
  *copy = *object;
  fit_object_alloc_points (copy, object->n_points);
  if (object->points != NULL && copy->points != NULL)
    memcpy (copy->points, object->points,
        2 * (gsize) object->n_points * sizeof (gfloat));
  if (object->point_visible != NULL && copy->point_visible != NULL)
    memcpy (copy->point_visible, object->point_visible, object->n_points);
  copy->params = g_new0 (gdouble, object->n_params);
  if (object->params != NULL)
    memcpy (copy->params, object->params,
        (gsize) object->n_params * sizeof (gdouble));
  return copy;
}

void
gst_aam_fit_object_free (GstAamFitObject * object)
{
  if (object == NULL)
    return;
  fit_object_clear (object);
  g_free (object);
}

G_DEFINE_BOXED_TYPE (GstAamFitObject, gst_aam_fit_object,
    (GBoxedCopyFunc) gst_aam_fit_object_copy,
    (GBoxedFreeFunc) gst_aam_fit_object_free);

guint
gst_aam_fit_object_get_id (const GstAamFitObject * object)
{
  g_return_val_if_fail (object != NULL, 0);
  return object->id;
}

GstAamFitState
gst_aam_fit_object_get_state (const GstAamFitObject * object)
{
  g_return_val_if_fail (object != NULL, GST_AAM_FIT_STATE_LOST);
  return object->state;
}

const gfloat *
gst_aam_fit_object_get_points (const GstAamFitObject * object,
    guint * n_coords)
{
  g_return_val_if_fail (object != NULL, NULL);
  if (n_coords != NULL)
    *n_coords = 2 * object->n_points;
  return object->n_points > 0 ? object->points : NULL;
}

guint
gst_aam_fit_object_get_n_points (const GstAamFitObject * object)
{
  g_return_val_if_fail (object != NULL, 0);
  return object->n_points;
}

gdouble
gst_aam_fit_object_get_visible_fraction (const GstAamFitObject * object)
{
  g_return_val_if_fail (object != NULL, 0.0);
  return object->visible_fraction;
}

const guint8 *
gst_aam_fit_object_get_point_visible (const GstAamFitObject * object,
    guint * n_points)
{
  g_return_val_if_fail (object != NULL, NULL);
  if (object->n_points == 0 || object->point_visible == NULL) {
    if (n_points != NULL)
      *n_points = 0;
    return NULL;
  }
  if (n_points != NULL)
    *n_points = object->n_points;
  return object->point_visible;
}

const gdouble *
gst_aam_fit_object_get_params (const GstAamFitObject * object,
    guint * n_params)
{
  g_return_val_if_fail (object != NULL, NULL);
  if (n_params != NULL)
    *n_params = object->n_params;
  return object->n_params > 0 ? object->params : NULL;
}

void
gst_aam_fit_object_get_pose (const GstAamFitObject * object, gdouble * scale,
    gdouble * rotation, gdouble * tx, gdouble * ty)
{
  g_return_if_fail (object != NULL);
  if (scale != NULL)
    *scale = object->scale;
  if (rotation != NULL)
    *rotation = object->rotation;
  if (tx != NULL)
    *tx = object->tx;
  if (ty != NULL)
    *ty = object->ty;
}

gdouble
gst_aam_fit_object_get_error (const GstAamFitObject * object,
    gdouble * error_threshold)
{
  g_return_val_if_fail (object != NULL, 0.0);
  if (error_threshold != NULL)
    *error_threshold = object->error_threshold;
  return object->error;
}
