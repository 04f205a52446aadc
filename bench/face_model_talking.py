#!/usr/bin/env python3
"""The shipped face model (58 IMM points) on the FGNet talking face (68 points
of another markup): `facedetect ! aamtrack model=face init=roi` through
aam-track, scored on frames 100-199.

The two markups differ, so a correspondence is fixed on frames 0-99: each of
the 58 model points is matched to the talking-face point it lies nearest to
on average over those frames. Frames 100-199 are then scored on those
pairs: mean point error (px) per frame with a fit.

  bench/face_model_talking.py [BUILD_DIR] [DATA_DIR]    (defaults: build ../shared/data)

Exits 77 when the talking face is absent.
"""
import json
import math
import os
import subprocess
import sys
import tempfile


def read_pts(path):
    text = open(path).read()
    values = text.split('{', 1)[1].split('}', 1)[0].split()
    v = [float(x) for x in values]
    return list(zip(v[0::2], v[1::2]))


def main():
    build = sys.argv[1] if len(sys.argv) > 1 else 'build'
    data = sys.argv[2] if len(sys.argv) > 2 else '../shared/data'
    faces = os.path.join(data, 'talking_face')
    if not os.path.isdir(faces):
        print(f'face_model_talking: {faces} is absent: skipped')
        return 77
    truth = [read_pts(os.path.join(faces, 'points', f'franck_{i:05d}.pts')) for i in range(200)]
    with tempfile.TemporaryDirectory() as tmp:
        fits_path = os.path.join(tmp, 'fits.jsonl')
        env = dict(os.environ, GST_PLUGIN_PATH=os.path.join(build, 'gst'))
        cmd = [os.path.join(build, 'gst', 'aam-track'), '--model', 'face', '--init', 'roi',
               '--detector', 'facedetect', '--out', fits_path,
               os.path.join(faces, 'images', 'franck_%05d.jpg')]
        print('$', ' '.join(cmd))
        subprocess.run(cmd, env=env, check=True, stderr=subprocess.DEVNULL)
        fits = {}
        for line in open(fits_path):
            record = json.loads(line)
            objects = [o for o in record['objects'] if o['state'] != 'lost']
            if objects:
                fits[record['frame']] = objects[0]['points']
    train = [i for i in range(100) if i in fits]
    test = range(100, 200)
    if not train:
        print('face_model_talking: no fit on frames 0-99: no correspondence')
        return 1
    n_model = len(fits[train[0]])
    # The correspondence: model point -> the talking-face point nearest on average.
    pairs = []
    for m in range(n_model):
        best = min(range(68), key=lambda t: sum(math.dist(fits[i][m], truth[i][t]) for i in train))
        pairs.append(best)
    def frame_errors(frames, points):
        return sorted(sum(math.dist(fits[i][m], truth[i][pairs[m]]) for m in points) / len(points)
                      for i in frames if i in fits)

    errors = frame_errors(test, range(n_model))
    # IMM points 13-57: eyes, brows, mouth, nose (0-12 are the jaw, whose
    # points sit elsewhere along the contour in the other markup).
    inner = frame_errors(test, range(13, n_model))
    floor = frame_errors(train, range(n_model))
    print(f'frames 0-99 with a fit (correspondence): {len(train)}/100; '
          f'distinct talking-face points used: {len(set(pairs))} of 68')
    if not errors:
        print('frames 100-199: no fit')
        return 1
    print(f'frames 100-199 with a fit: {len(errors)}/100; mean point error {sum(errors) / len(errors):.2f} px, '
          f'median frame {errors[len(errors) // 2]:.2f} px, worst frame {errors[-1]:.2f} px')
    print(f'  without the jaw (IMM points 13-57): mean {sum(inner) / len(inner):.2f} px')
    print(f'  the same pairs on frames 0-99, where they were chosen: mean {sum(floor) / len(floor):.2f} px')
    return 0


if __name__ == '__main__':
    sys.exit(main())
