#!/usr/bin/python3
"""The GstAam GObject-Introspection bindings, from Python, on a real pipeline.

A synthetic cassette sequence in which the object leaves the frame and comes
back (aam-synth --leaves-frame) runs through aamtrack; a pad probe after the
element reads every GstAamFitMeta through GstAam (points, pose, parameters,
triangles, lost objects) and the test checks, frame by frame, that

  * the meta and the element's `aamtrack` bus message of the same timestamp
    hold the same objects (id, state, error, iterations, converged, frame
    size, every point, pose, parameters, visible fraction, per-landmark
    visibility flags) and triangles;
  * the points are where the ground truth (groundtruth.csv) puts the object,
    inside the frame, and the object is reported lost when it leaves;
  * the pose is the one the points imply (the centroid of the landmarks is
    the translation; between two frames the points move by the similarity
    the two poses differ by), the parameters are the model's count and move,
    the triangles are the model's (aam-info) and index its points;
  * the C getters behave on a buffer built here (no meta -> None, an object
    added through GstAam reads back, an index out of range -> None);
  * with robust=true on a sequence whose object is partly hidden by clutter
    (aam-synth --occluder clutter), meta and bus message agree on the
    visibility too, landmarks are flagged occluded (0) on the frames of the
    occlusion where the object is tracked, and on no clean frame; without
    robust every flag is 1 and the visible fraction is the part of the
    object inside the frame (below 1 while it slides out).

Environment (set by tests/python/meson.build, or by the install test for an
installed tree): GST_PLUGIN_PATH, GI_TYPELIB_PATH, AAM_TOOLS_DIR (aam-synth,
aam-build, aam-info), optionally AAM_FIXTURE_DIR (model + sequence to reuse).
Exit status 0 pass, 1 fail, 77 skipped (no python3-gst-1.0 overrides).
"""
import csv
import math
import os
import re
import struct
import subprocess
import sys
import tempfile

import gi

gi.require_version('Gst', '1.0')
gi.require_version('GstAam', '1.0')
from gi.repository import GLib, Gst, GstAam  # noqa: E402

FRAMES = 60
failures = []


def check(cond, what):
    if not cond:
        failures.append(what)
        print('FAIL:', what, file=sys.stderr)
    return cond


def tool(name):
    return os.path.join(os.environ['AAM_TOOLS_DIR'], name)


def make_fixture(root):
    """The synthetic sequence (the object leaves over [0.4, 0.55) of it), a
    model built from its training views and a sequence with an occluder
    (textured clutter over 30 % of the object over [0.35, 0.65) of it)."""
    synth = os.path.join(root, 'synth')
    occluded = os.path.join(root, 'synth-occluded')
    model = os.path.join(root, 'cassette.aam')
    if not os.path.exists(model):
        subprocess.run([tool('aam-synth'), '--out', synth, '--frames', str(FRAMES),
                        '--leaves-frame'], check=True, stdout=subprocess.DEVNULL)
        subprocess.run([tool('aam-build'), '--out', model, os.path.join(synth, 'train')],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    if not os.path.exists(os.path.join(occluded, 'sequence', 'occlusion.csv')):
        subprocess.run([tool('aam-synth'), '--out', occluded, '--frames', str(FRAMES),
                        '--occluder', 'clutter', '--occluded', '0.3'],
                       check=True, stdout=subprocess.DEVNULL)
    return model, os.path.join(synth, 'sequence'), os.path.join(occluded, 'sequence')


def read_truth(sequence_dir):
    truth = {}
    with open(os.path.join(sequence_dir, 'groundtruth.csv')) as f:
        for row in csv.DictReader(f):
            frame = int(row['frame'])
            if row['present'] == '1':
                n = (len(row) - 2) // 2
                truth[frame] = [(float(row[f'x{i}']), float(row[f'y{i}'])) for i in range(n)]
            else:
                truth[frame] = None
    return truth


def model_triangles(model):
    out = subprocess.run([tool('aam-info'), model], check=True, capture_output=True,
                         text=True).stdout
    m = re.search(r'(\d+)\s+triangles', out) or re.search(r'triangles\D*(\d+)', out)
    return int(m.group(1)) if m else None


def copy_meta(buffer):
    meta = GstAam.buffer_get_fit_meta(buffer)
    if meta is None:
        return None
    objects = []
    for i in range(meta.get_n_objects()):
        o = meta.get_object(i)
        scale, rotation, tx, ty = o.get_pose()
        error, threshold = o.get_error()
        # The struct fields agree with the getters.
        check((o.id, o.state, o.scale, o.rotation, o.tx, o.ty, o.error, o.visible_fraction) ==
              (o.get_id(), o.get_state(), scale, rotation, tx, ty, error,
               o.get_visible_fraction()),
              'fields differ from getters')
        check(o.get_n_points() == len(o.get_points() or []) // 2, 'get_n_points')
        objects.append({
            'id': o.get_id(), 'state': o.get_state(),
            'points': list(o.get_points() or []), 'n_points': len(o.get_points() or []) // 2,
            'pose': (scale, rotation, tx, ty),
            'params': list(o.get_params() or []), 'n_params': len(o.get_params() or []),
            'error': error, 'threshold': threshold,
            'iterations': o.iterations, 'converged': bool(o.converged),
            'visible_fraction': o.get_visible_fraction(),
            'point_visible': list(o.get_point_visible() or [])})
    check(meta.get_object(meta.get_n_objects()) is None, 'object past the end is not None')
    return {'width': meta.get_width(), 'height': meta.get_height(),
            'n_lost': meta.get_n_lost(),
            'triangles': list(meta.get_triangle_indices() or []), 'objects': objects}


def run_pipeline(model, sequence_dir, robust=False):
    pipeline = Gst.parse_launch(
        f'multifilesrc location="{sequence_dir}/frame_%05d.png" index=0 '
        'caps=image/png,framerate=25/1 ! pngdec ! videoconvert '
        f'! aamtrack name=track model="{model}" robust={str(robust).lower()} '
        '! fakesink sync=false')
    metas = {}

    def probe(pad, info):
        buf = info.get_buffer()
        metas[buf.pts] = copy_meta(buf)
        return Gst.PadProbeReturn.OK

    pipeline.get_by_name('track').get_static_pad('src').add_probe(Gst.PadProbeType.BUFFER, probe)
    bus = pipeline.get_bus()
    pipeline.set_state(Gst.State.PLAYING)
    messages = {}
    while True:
        msg = bus.timed_pop_filtered(
            120 * Gst.SECOND,
            Gst.MessageType.ELEMENT | Gst.MessageType.EOS | Gst.MessageType.ERROR)
        if msg is None:
            check(False, 'pipeline timed out')
            break
        if msg.type == Gst.MessageType.EOS:
            break
        if msg.type == Gst.MessageType.ERROR:
            err, debug = msg.parse_error()
            check(False, f'pipeline error: {err.message} ({debug})')
            break
        s = msg.get_structure()
        if s is None or s.get_name() != 'aamtrack':
            continue
        objects = []
        for o in s.get_value('objects'):
            objects.append({k: o.get_value(k) for k in (
                'id', 'state', 'error', 'converged', 'iterations', 'frame-width',
                'frame-height', 'scale', 'rotation', 'tx', 'ty', 'visible-fraction')})
            objects[-1]['points'] = list(o.get_value('points'))
            objects[-1]['params'] = list(o.get_value('params'))
            objects[-1]['point-visible'] = list(o.get_value('point-visible'))
        messages[s.get_value('timestamp')] = {
            'objects': objects, 'triangles': list(s.get_value('triangles'))}
    pipeline.set_state(Gst.State.NULL)
    return metas, messages


def close(a, b, tol):
    return abs(a - b) <= tol


def similarity(src, dst):
    """Least-squares similarity dst ~ s R(theta) src + t: (s, theta)."""
    n = len(src)
    sx = sum(p[0] for p in src) / n
    sy = sum(p[1] for p in src) / n
    dx = sum(p[0] for p in dst) / n
    dy = sum(p[1] for p in dst) / n
    a = b = norm = 0.0
    for (x, y), (u, v) in zip(src, dst):
        x, y, u, v = x - sx, y - sy, u - dx, v - dy
        a += x * u + y * v
        b += x * v - y * u
        norm += x * x + y * y
    return math.hypot(a, b) / norm, math.atan2(b, a)


def pairs(flat):
    return list(zip(flat[0::2], flat[1::2]))


def check_api_on_own_buffer():
    buf = Gst.Buffer.new_allocate(None, 16, None)
    check(GstAam.buffer_get_fit_meta(buf) is None, 'a buffer without meta gives a meta')
    tri = GLib.Bytes.new(struct.pack('=3I', 0, 1, 2))   # native-endian guint32
    meta = GstAam.buffer_add_aam_fit_meta(buf, 320, 240, tri)
    # The counts are the arrays' own lengths (add_object, which takes them
    # apart, is C only): a binding cannot make the meta read past a list.
    check(not hasattr(meta, 'add_object'), 'add_object (separate counts) is visible to bindings')
    meta.append_object(7, GstAam.FitState.LOST, [1.5, 2.5, 3.5, 4.5, 5.5, 6.5], [0.25, -1.0])
    back = GstAam.buffer_get_fit_meta(buf)
    check(back is not None and back.get_n_objects() == 1, 'added object not read back')
    got = back.get_object(0)
    check(got.get_id() == 7 and got.get_state() == GstAam.FitState.LOST, 'id/state not read back')
    check(list(got.get_points()) == [1.5, 2.5, 3.5, 4.5, 5.5, 6.5], 'points not read back')
    check(list(got.get_params()) == [0.25, -1.0], 'params not read back')
    check(list(back.get_triangle_indices()) == [0, 1, 2], 'triangles not read back')
    check(back.get_n_lost() == 1, 'lost count')
    check(GstAam.fit_state_get_name(GstAam.FitState.TRACKING) == 'tracking', 'state name')
    check((back.get_width(), back.get_height()) == (320, 240), 'frame size')
    check(tuple(got.get_pose()) == (1.0, 0.0, 0.0, 0.0), f'pose of a new object: {got.get_pose()}')
    # A new object is wholly visible: fraction 1, one flag 1 per point.
    check(got.get_n_points() == 3, f'get_n_points {got.get_n_points()}')
    check(got.get_visible_fraction() == 1.0, f'visible fraction {got.get_visible_fraction()}')
    check(list(got.get_point_visible()) == [1, 1, 1],
          f'point flags of a new object: {list(got.get_point_visible())}')
    # The counts and arrays cannot be written from Python (a larger count
    # would make the getters read past the arrays).
    for field, value in (('n_points', 100000000), ('n_params', 100000000), ('points', 0),
                         ('point_visible', 0)):
        try:
            setattr(got, field, value)
            check(False, f'{field} is writable from Python')
        except (RuntimeError, TypeError, AttributeError):
            pass
    try:
        back.n_objects = 1000
        check(False, 'n_objects is writable from Python')
    except (RuntimeError, TypeError, AttributeError):
        pass
    check(back.get_n_objects() == 1, 'object count changed')
    del back, meta, buf   # the Python object is a copy: it outlives the buffer
    check(list(got.get_points()) == [1.5, 2.5, 3.5, 4.5, 5.5, 6.5], 'copy lost its points')
    check(list(got.get_point_visible()) == [1, 1, 1], 'copy lost its point flags')


def compare_objects(where, meta_objects, msg):
    """Meta vs bus message: every visibility figure the same. Returns the
    number of flags compared."""
    compared = 0
    for o, m in zip(meta_objects, msg):
        check(o['visible_fraction'] == m['visible-fraction'],
              f'{where}: visible fraction {o["visible_fraction"]} vs bus {m["visible-fraction"]}')
        check(0.0 <= o['visible_fraction'] <= 1.0,
              f'{where}: visible fraction {o["visible_fraction"]} outside [0, 1]')
        check(len(o['point_visible']) == o['n_points'],
              f'{where}: {len(o["point_visible"])} flags for {o["n_points"]} points')
        check(o['point_visible'] == m['point-visible'],
              f'{where}: flags {o["point_visible"]} vs bus {m["point-visible"]}')
        check(all(v in (0, 1) for v in o['point_visible']), f'{where}: flags not 0/1')
        compared += len(o['point_visible'])
    return compared


def check_occluded_run(model, sequence_dir):
    """robust=true through the occluded sequence: meta == bus, and flags 0
    where the occluder is, on no clean frame."""
    metas, messages = run_pipeline(model, sequence_dir, robust=True)
    frame_pts = sorted(metas)
    check(len(frame_pts) == FRAMES, f'occluded: {len(frame_pts)} buffers, expected {FRAMES}')
    check(sorted(messages) == frame_pts, 'occluded: bus messages and buffers differ')
    # aam-synth's window: frames [ceil(0.35 n), ceil(0.65 n)).
    begin, end = (7 * FRAMES + 19) // 20, (13 * FRAMES + 19) // 20
    tracked_window = flagged_window = compared = 0
    for frame, pts in enumerate(frame_pts):
        meta = metas[pts]
        where = f'occluded frame {frame}'
        if not check(meta is not None, f'{where}: no GstAamFitMeta'):
            continue
        msg = messages.get(pts, {'objects': []})['objects']
        check(len(meta['objects']) == len(msg), f'{where}: object counts differ')
        compared += compare_objects(where, meta['objects'], msg)
        for o in meta['objects']:
            if o['state'] == GstAam.FitState.LOST:
                continue
            hidden = o['point_visible'].count(0)
            if begin <= frame < end:
                tracked_window += 1
                flagged_window += hidden > 0
            else:
                check(hidden == 0, f'{where}: {hidden} landmarks flagged on a clean frame')
    check(tracked_window >= (end - begin) // 2,
          f'occluded: tracked on {tracked_window} of {end - begin} occluded frames')
    check(flagged_window >= 0.9 * tracked_window,
          f'occluded: landmarks flagged on {flagged_window} of {tracked_window} tracked '
          'occluded frames')
    print(f'robust: tracked {tracked_window} of {end - begin} occluded frames, landmarks '
          f'flagged on {flagged_window}; {compared} flags compared with the bus', file=sys.stderr)


def main():
    Gst.init(None)
    try:
        # GstValueList in a structure needs the python3-gst-1.0 overrides.
        Gst.Structure.from_string('x, l={ 1, 2 }')[0].get_value('l')
    except TypeError:
        print('skipped: python3-gst-1.0 (Gst overrides) missing', file=sys.stderr)
        return 77
    if Gst.ElementFactory.find('aamtrack') is None:
        print('FAIL: aamtrack not found (GST_PLUGIN_PATH)', file=sys.stderr)
        return 1

    check_api_on_own_buffer()

    with tempfile.TemporaryDirectory(prefix='aam-gi-') as tmp:
        fixture = os.environ.get('AAM_FIXTURE_DIR') or tmp
        os.makedirs(fixture, exist_ok=True)
        model, sequence_dir, occluded_dir = make_fixture(fixture)
        truth = read_truth(sequence_dir)
        n_model_triangles = model_triangles(model)
        metas, messages = run_pipeline(model, sequence_dir)
        check_occluded_run(model, occluded_dir)

    frame_pts = sorted(metas)
    check(len(frame_pts) == FRAMES, f'{len(frame_pts)} buffers, expected {FRAMES}')
    check(sorted(messages) == frame_pts, 'bus messages and buffers have different timestamps')

    tracked_frames = lost_frames = compared_points = compared_flags = 0
    partly_outside = 0   # tracked frames whose visible fraction is below 1
    reference = None   # (points, pose) of the first tracked frame
    params_seen = set()
    first_absent = int(math.ceil(0.4 * FRAMES))
    for frame, pts in enumerate(frame_pts):
        meta = metas[pts]
        if not check(meta is not None, f'frame {frame}: no GstAamFitMeta'):
            continue
        where = f'frame {frame}'
        message = messages.get(pts, {'objects': [], 'triangles': []})
        msg = message['objects']
        # --- meta == bus message ------------------------------------------
        check(len(meta['objects']) == len(msg),
              f'{where}: {len(meta["objects"])} objects in the meta, {len(msg)} on the bus')
        for o, m in zip(meta['objects'], msg):
            check(o['id'] == m['id'], f'{where}: id {o["id"]} vs {m["id"]}')
            check(GstAam.fit_state_get_name(o['state']) == m['state'],
                  f'{where}: state {o["state"]} vs {m["state"]}')
            check(o['error'] == m['error'], f'{where}: error {o["error"]} vs {m["error"]}')
            check(o['iterations'] == m['iterations'] and o['converged'] == m['converged'],
                  f'{where}: iterations/converged differ')
            check((meta['width'], meta['height']) == (m['frame-width'], m['frame-height']),
                  f'{where}: frame size differs')
            check(len(o['points']) == 2 * o['n_points'] == len(m['points']),
                  f'{where}: point counts differ')
            for k, (a, b) in enumerate(zip(o['points'], m['points'])):
                if not check(close(a, b, 1e-4 * max(1.0, abs(b))),
                             f'{where}: coordinate {k}: meta {a}, bus {b}'):
                    break
                compared_points += 1
            check(o['pose'] == (m['scale'], m['rotation'], m['tx'], m['ty']),
                  f'{where}: pose {o["pose"]} vs bus {(m["scale"], m["rotation"], m["tx"], m["ty"])}')
            check(o['params'] == m['params'],
                  f'{where}: {len(o["params"])} parameters differ from the bus message\'s')
        compared_flags += compare_objects(where, meta['objects'], msg)
        for o in meta['objects']:
            # Without robust nothing is flagged occluded.
            check(all(v == 1 for v in o['point_visible']),
                  f'{where}: a landmark flagged occluded without robust')
            partly_outside += (o['state'] != GstAam.FitState.LOST and
                               o['visible_fraction'] < 1.0)
        # --- triangles ------------------------------------------------------
        tri = meta['triangles']
        check(len(tri) > 0 and len(tri) % 3 == 0, f'{where}: {len(tri)} triangle indices')
        check(tri == message['triangles'], f'{where}: triangles differ from the bus message\'s')
        if n_model_triangles is not None:
            check(len(tri) == 3 * n_model_triangles,
                  f'{where}: {len(tri) // 3} triangles, aam-info says {n_model_triangles}')
        for o in meta['objects']:
            check(all(0 <= t < o['n_points'] for t in tri), f'{where}: triangle index out of range')
        # --- lost objects and the ground truth ------------------------------
        lost = [o for o in meta['objects'] if o['state'] == GstAam.FitState.LOST]
        live = [o for o in meta['objects'] if o['state'] != GstAam.FitState.LOST]
        check(meta['n_lost'] == len(lost), f'{where}: get_n_lost {meta["n_lost"]} != {len(lost)}')
        states = [o['state'] == GstAam.FitState.LOST for o in meta['objects']]
        check(states == sorted(states), f'{where}: lost objects are not listed last')
        lost_frames += bool(lost)
        gt = truth[frame]
        if gt is None:
            check(not live, f'{where}: {len(live)} object(s) reported tracked while the '
                  'cassette is out of the frame')
            continue
        inside = all(-0.5 <= x <= 175.5 and -0.5 <= y <= 143.5 for x, y in gt)
        if not inside or not live:
            continue
        check(len(live) == 1, f'{where}: {len(live)} live objects, one cassette')
        o = live[0]
        tracked_frames += 1
        pts_xy = pairs(o['points'])
        err = sum(math.hypot(x - u, y - v) for (x, y), (u, v) in zip(pts_xy, gt)) / len(gt)
        check(err < 2.0, f'{where}: mean point error {err:.2f} px against the ground truth')
        check(all(-0.5 <= x <= meta['width'] - 0.5 and -0.5 <= y <= meta['height'] - 0.5
                  for x, y in pts_xy), f'{where}: points outside the frame')
        # --- pose vs points -------------------------------------------------
        scale, rotation, tx, ty = o['pose']
        cx = sum(p[0] for p in pts_xy) / len(pts_xy)
        cy = sum(p[1] for p in pts_xy) / len(pts_xy)
        check(math.hypot(cx - tx, cy - ty) < 0.5,
              f'{where}: pose translation ({tx:.2f}, {ty:.2f}), points centroid ({cx:.2f}, {cy:.2f})')
        check(scale > 0 and all(map(math.isfinite, o['pose'])), f'{where}: pose {o["pose"]}')
        # Against the first tracked frame: the points moved by the similarity
        # the poses differ by, up to the (small) change of shape parameters
        # (measured: 0.2 % of scale, 2e-4 rad over the sequence).
        if reference is None:
            reference = (pts_xy, o['pose'])
        s, theta = similarity(reference[0], pts_xy)
        ds = scale / reference[1][0]
        dtheta = math.remainder(rotation - reference[1][1], 2 * math.pi)
        check(close(s, ds, 0.01 * ds), f'{where}: scale ratio {ds:.4f}, points say {s:.4f}')
        check(close(theta, dtheta, 0.005),
              f'{where}: rotation change {dtheta:.4f}, points say {theta:.4f}')
        # --- parameters -----------------------------------------------------
        check(len(o['params']) == o['n_params'] > 0 and all(map(math.isfinite, o['params'])),
              f'{where}: {len(o["params"])} parameters')
        params_seen.add(tuple(round(c, 6) for c in o['params']))

    check(tracked_frames >= FRAMES // 2, f'only {tracked_frames} frames tracked against the truth')
    check(lost_frames >= 1, 'no lost object although the cassette leaves the frame')
    lost_at = [f for f, p in enumerate(frame_pts)
               if metas[p] and any(o['state'] == GstAam.FitState.LOST for o in metas[p]['objects'])]
    check(bool(lost_at) and first_absent - 3 <= lost_at[0] <= first_absent + 3,
          f'lost at frames {lost_at}, the object leaves at frame {first_absent}')
    check(len(params_seen) > FRAMES // 4, f'only {len(params_seen)} distinct parameter vectors')
    check(compared_points > 0, 'no points compared')
    check(compared_flags > 0, 'no visibility flags compared')
    check(partly_outside > 0, 'the visible fraction never fell below 1 while the object '
          'slid out of the frame')
    print(f'{len(frame_pts)} frames, {tracked_frames} checked against the truth, '
          f'lost in frames {lost_at}, {compared_points} coordinates compared with the bus',
          file=sys.stderr)
    if failures:
        print(f'{len(failures)} failure(s)', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
