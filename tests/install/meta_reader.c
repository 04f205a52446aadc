/* Compiled by install_test.sh against the *installed* gstaammeta-1.0.pc:
 * a buffer gets a GstAamFitMeta with one object, read back through the
 * function getters (gst_aam_buffer_get_fit_meta and friends) and the
 * struct fields. Exit status 0 when everything reads back. */
#include <gstaammeta.h>

#include <stdio.h>

#define CHECK(cond) do { if (!(cond)) { \
      fprintf (stderr, "meta_reader: check failed: %s\n", #cond); \
      return 1; } } while (0)

int
main (int argc, char **argv)
{
  static const gfloat points[] = { 1.5f, 2.5f, 3.5f, 4.5f, 5.5f, 6.5f };
  static const gdouble params[] = { 0.25, -1.0 };
  static const guint32 tri[] = { 0, 1, 2 };
  GstBuffer *buffer;
  GBytes *triangles;
  GstAamFitMeta *meta;
  GstAamFitObject *object, *copy;
  const gfloat *p;
  const gdouble *c;
  const guint32 *t;
  guint n = 0;
  gdouble scale = 0, rotation = 0, tx = 0, ty = 0, threshold = 0;

  gst_init (&argc, &argv);
  buffer = gst_buffer_new_allocate (NULL, 16, NULL);
  CHECK (gst_aam_buffer_get_fit_meta (buffer) == NULL);
  triangles = g_bytes_new (tri, sizeof (tri));
  meta = gst_buffer_add_aam_fit_meta (buffer, 176, 144, triangles);
  g_bytes_unref (triangles);
  object = gst_aam_fit_meta_add_object (meta, 3, GST_AAM_FIT_STATE_TRACKING,
      3, points, 2, params);
  object->scale = 2.0;
  object->rotation = 0.5;
  object->tx = 10.0;
  object->ty = 20.0;
  object->error = 0.125;
  object->error_threshold = 0.5;
  gst_aam_fit_meta_add_object (meta, 4, GST_AAM_FIT_STATE_LOST, 3, points, 2,
      params);

  meta = gst_aam_buffer_get_fit_meta (buffer);
  CHECK (meta != NULL && meta == gst_buffer_get_aam_fit_meta (buffer));
  CHECK (gst_aam_fit_meta_get_width (meta) == 176);
  CHECK (gst_aam_fit_meta_get_height (meta) == 144);
  CHECK (gst_aam_fit_meta_get_n_objects (meta) == 2);
  CHECK (gst_aam_fit_meta_get_n_lost (meta) == 1);
  CHECK (gst_aam_fit_meta_get_object (meta, 2) == NULL);
  object = gst_aam_fit_meta_get_object (meta, 0);
  CHECK (object == &meta->objects[0]);
  CHECK (gst_aam_fit_object_get_id (object) == 3);
  CHECK (gst_aam_fit_object_get_state (object) == GST_AAM_FIT_STATE_TRACKING);
  p = gst_aam_fit_object_get_points (object, &n);
  CHECK (n == 6 && p[0] == 1.5f && p[5] == 6.5f);
  c = gst_aam_fit_object_get_params (object, &n);
  CHECK (n == 2 && c[0] == 0.25 && c[1] == -1.0);
  gst_aam_fit_object_get_pose (object, &scale, &rotation, &tx, &ty);
  CHECK (scale == 2.0 && rotation == 0.5 && tx == 10.0 && ty == 20.0);
  CHECK (gst_aam_fit_object_get_error (object, &threshold) == 0.125);
  CHECK (threshold == 0.5);
  t = gst_aam_fit_meta_get_triangle_indices (meta, &n);
  CHECK (n == 3 && t[0] == 0 && t[1] == 1 && t[2] == 2);
  CHECK (gst_aam_fit_object_get_state (gst_aam_fit_meta_get_object (meta,
              1)) == GST_AAM_FIT_STATE_LOST);

  /* The boxed copy owns its arrays: it outlives the buffer. */
  copy = g_boxed_copy (GST_AAM_TYPE_FIT_OBJECT, object);
  gst_buffer_unref (buffer);
  p = gst_aam_fit_object_get_points (copy, &n);
  CHECK (n == 6 && p[4] == 5.5f && copy->params[1] == -1.0);
  g_boxed_free (GST_AAM_TYPE_FIT_OBJECT, copy);
  printf ("meta_reader: ok\n");
  return 0;
}
