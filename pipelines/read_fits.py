#!/usr/bin/python3
"""Reads the fits of aamtrack from Python: the GstAamFitMeta of every buffer
(through the GstAam GObject-Introspection bindings, in a pad probe) and the
`aamtrack` element message of the same frame on the bus.

    read_fits.py [MODEL] [PATTERN] [START]

Defaults as the shell scripts: the synthetic cassette model and sequence
(see README.md). Needs python3-gi and python3-gst-1.0 (Debian), and finds
the plugin and the GstAam typelib through GST_PLUGIN_PATH and
GI_TYPELIB_PATH: run it inside `meson devenv -C build`, or set them to the
installed <libdir>/gstreamer-1.0 and <libdir>/girepository-1.0 (plus
LD_LIBRARY_PATH=<libdir> when that is not a system library directory).
"""
import os
import sys

import gi

gi.require_version('Gst', '1.0')
gi.require_version('GstAam', '1.0')
from gi.repository import GLib, Gst, GstAam  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def first_existing(*paths):
    return next((p for p in paths if os.path.exists(p)), paths[0])


def meta_objects(buffer):
    """The objects of the buffer's GstAamFitMeta as plain dicts, or None when
    the buffer has no meta. Everything is copied: the meta dies with the
    buffer."""
    meta = GstAam.buffer_get_fit_meta(buffer)
    if meta is None:
        return None
    objects = []
    for i in range(meta.get_n_objects()):
        o = meta.get_object(i)
        scale, rotation, tx, ty = o.get_pose()
        error, threshold = o.get_error()
        objects.append({
            'id': o.get_id(),
            'state': GstAam.fit_state_get_name(o.get_state()),
            'points': list(o.get_points()),      # x0, y0, x1, y1, ...
            'pose': (scale, rotation, tx, ty),
            'params': list(o.get_params()),
            'error': error,
            'error_threshold': threshold,
            'iterations': o.iterations,
            'converged': bool(o.converged),
            # The fraction of the object the fit saw, and per landmark 1
            # (visible) or 0 (flagged occluded: aamtrack robust=true).
            'visible_fraction': o.get_visible_fraction(),
            'point_visible': list(o.get_point_visible() or []),
        })
    return {'width': meta.get_width(), 'height': meta.get_height(),
            'triangles': list(meta.get_triangle_indices() or []),
            'objects': objects}


def on_buffer(pad, info, frames):
    buffer = info.get_buffer()
    frames[buffer.pts] = meta_objects(buffer)
    return Gst.PadProbeReturn.OK


def message_objects(structure):
    """The objects of an `aamtrack` element message: a list of structures."""
    out = []
    for s in structure.get_value('objects'):
        out.append({'id': s.get_value('id'), 'state': s.get_value('state'),
                    'error': s.get_value('error'),
                    'points': list(s.get_value('points')),
                    'visible_fraction': s.get_value('visible-fraction'),
                    'point_visible': list(s.get_value('point-visible'))})
    return out


def main(argv):
    model = argv[1] if len(argv) > 1 else first_existing(
        os.path.join(ROOT, 'cassette.aam'), os.path.join(ROOT, 'out', 'cassette.aam'),
        os.path.join(ROOT, 'out', 'demo', 'cassette.aam'),
        os.path.join(ROOT, 'models', 'cassette.aam'))
    synth = first_existing(os.path.join(ROOT, 'out', 'synth'),
                           os.path.join(ROOT, 'out', 'demo', 'synth'))
    pattern = argv[2] if len(argv) > 2 else os.path.join(
        synth, 'sequence', 'frame_%05d.png')
    start = int(argv[3]) if len(argv) > 3 else 0
    if not os.path.isfile(model):
        sys.exit(f"read_fits.py: model '{model}' not found (build one with aam-build, see README.md)")

    Gst.init(None)
    decoder = 'jpegdec' if pattern.lower().endswith(('.jpg', '.jpeg')) else 'pngdec'
    caps = 'image/jpeg' if decoder == 'jpegdec' else 'image/png'
    pipeline = Gst.parse_launch(
        f'multifilesrc location="{pattern}" index={start} start-index={start} '
        f'caps={caps},framerate=25/1 ! {decoder} ! videoconvert '
        f'! aamtrack name=track model="{model}" ! fakesink sync=false')
    frames = {}
    pipeline.get_by_name('track').get_static_pad('src').add_probe(
        Gst.PadProbeType.BUFFER, on_buffer, frames)

    # The element posts its message before it pushes the buffer, so the
    # probe may run after the message is popped here: pair them at the end.
    bus = pipeline.get_bus()
    pipeline.set_state(Gst.State.PLAYING)
    messages = []
    status = 0
    while True:
        msg = bus.timed_pop_filtered(
            Gst.CLOCK_TIME_NONE,
            Gst.MessageType.ELEMENT | Gst.MessageType.EOS | Gst.MessageType.ERROR)
        if msg.type == Gst.MessageType.EOS:
            break
        if msg.type == Gst.MessageType.ERROR:
            err, debug = msg.parse_error()
            print(f'error: {err.message} ({debug})', file=sys.stderr)
            status = 1
            break
        s = msg.get_structure()
        if s is not None and s.get_name() == 'aamtrack':
            messages.append((s.get_value('timestamp'), message_objects(s)))
    pipeline.set_state(Gst.State.NULL)

    for pts, bus_objects in messages:
        t = pts / Gst.SECOND
        for o in bus_objects:
            print(f"{t:7.3f}s bus:  id {o['id']} {o['state']:<11} "
                  f"error {o['error']:.4g} point 0 ({o['points'][0]:.1f}, {o['points'][1]:.1f}) "
                  f"visible {o['visible_fraction']:.2f}, "
                  f"{o['point_visible'].count(0)} points occluded")
        for o in (frames.get(pts) or {}).get('objects', []):
            scale, rotation, tx, ty = o['pose']
            print(f"{t:7.3f}s meta: id {o['id']} {o['state']:<11} "
                  f"scale {scale:.3f} rotation {rotation:+.3f} t ({tx:.1f}, {ty:.1f}) "
                  f"{len(o['params'])} params, {len(frames[pts]['triangles']) // 3} triangles")
    return status


if __name__ == '__main__':
    sys.exit(main(sys.argv))
