#!/usr/bin/env python3
"""aam-annotate's server over HTTP, without a browser: saves checked byte
for byte against the points sent, and every kind of bad input refused
with a message naming the fault while the folder stays as it was."""
import http.client
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import unittest
import urllib.parse

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import annotate_util as au  # noqa: E402

kTol = 1e-9  # the files carry 17 significant digits


def raw_get(port, target, host=None):
    """A request line sent as is (urllib would normalise the path)."""
    c = http.client.HTTPConnection('127.0.0.1', port, timeout=30)
    c.putrequest('GET', target, skip_host=True)
    c.putheader('Host', host or '127.0.0.1:%d' % port)
    c.endheaders()
    r = c.getresponse()
    body = r.read()
    c.close()
    return r.status, body


class FolderTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.mkdtemp(prefix='aam-annotate-test-')
        os.chmod(self.tmp, 0o755)
        self.dir = os.path.join(self.tmp, 'images')
        os.mkdir(self.dir)
        os.chmod(self.dir, 0o755)
        au.write_png(os.path.join(self.dir, 'a.png'), 200, 150, 1)
        au.write_png(os.path.join(self.dir, 'b.png'), 320, 240, 2)  # another size in the same folder
        au.write_png(os.path.join(self.dir, 'c.png'), 200, 150, 3)
        self.server = None

    def tearDown(self):
        if self.server:
            self.server.stop()
        subprocess.run(['chmod', '-R', 'u+w', self.tmp])
        shutil.rmtree(self.tmp)

    def start(self, *args, **kw):
        self.server = au.Server(self.dir, *args, **kw)
        return self.server

    def assert_files(self, name, pts, size):
        rows, host = au.read_asf(os.path.join(self.dir, name + '.asf'))
        self.assertEqual(host, name + '.png')
        self.assertEqual(len(rows), len(pts))
        for (path, flags, xr, yr, idx, frm, to), (x, y), i in zip(rows, pts, range(len(pts))):
            self.assertEqual(idx, i)
            self.assertAlmostEqual(xr, x / size[0], delta=kTol)
            self.assertAlmostEqual(yr, y / size[1], delta=kTol)
        for (x, y), (px, py) in zip(pts, au.read_pts(os.path.join(self.dir, name + '.pts'))):
            self.assertAlmostEqual(px, x, delta=kTol)
            self.assertAlmostEqual(py, y, delta=kTol)
        return rows

    def no_temporaries(self):
        left = [f for f in os.listdir(self.dir) if '.tmp-aam-annotate' in f or '.render-' in f]
        self.assertEqual(left, [])

    def test_saves_define_template_and_use_each_images_size(self):
        s = self.start()
        st, state = s.request('GET', '/api/state')
        self.assertEqual(st, 200)
        self.assertEqual(state['template']['num_points'], 0)
        self.assertEqual([(e['name'], e['width'], e['height']) for e in state['images']],
                         [('a.png', 200, 150), ('b.png', 320, 240), ('c.png', 200, 150)])
        a = [[10.5, 20.25], [190, 30], [100, 140], [0, 150]]
        st, r = s.request('PUT', '/api/annotation/a.png', {'points': a, 'version': 'none'})
        self.assertEqual(st, 200, r)
        rows = self.assert_files('a', a, (200, 150))
        # One closed path: each point connects to its neighbours, wrapping.
        self.assertEqual([(r[5], r[6]) for r in rows], [(3, 1), (0, 2), (1, 3), (2, 0)])
        self.assertTrue(os.path.exists(os.path.join(self.dir, 'aam-template.json')))
        b = [[310.0, 230.0], [5, 5], [160, 120], [319.5, 0.5]]
        st, r = s.request('PUT', '/api/annotation/b.png', {'points': b, 'version': 'none'})
        self.assertEqual(st, 200, r)
        self.assert_files('b', b, (320, 240))  # b's own size, not a's
        # Read back as saved.
        st, r = s.request('GET', '/api/annotation/b.png')
        for (x, y), (px, py) in zip(b, r['points']):
            self.assertAlmostEqual(px, x, delta=1e-6)
            self.assertAlmostEqual(py, y, delta=1e-6)
        # c is 200x150: a point valid in b is outside c; wrong counts refused.
        before = au.tree(self.dir)
        st, r = s.request('PUT', '/api/annotation/c.png', {'points': b, 'version': 'none'})
        self.assertEqual(st, 400)
        self.assertIn('outside the 200x150 image c.png', r['error'])
        st, r = s.request('PUT', '/api/annotation/c.png', {'points': a[:3], 'version': 'none'})
        self.assertEqual(st, 400)
        self.assertIn('3 points for c.png, the template', r['error'])
        self.assertEqual(au.tree(self.dir), before)
        self.no_temporaries()

    def test_two_images_sharing_a_stem(self):
        au.write_png(os.path.join(self.dir, 'a.ppm.png'), 10, 10)  # stem 'a.ppm': no clash
        with open(os.path.join(self.dir, 'c.bmp'), 'wb') as f:  # stem 'c', like c.png
            f.write(b'BM' + struct.pack('<IHHI', 58, 0, 0, 54) + struct.pack('<IiiHHIIiiII', 40, 1, 1, 1, 24, 0, 4, 0, 0, 0, 0)
                    + b'\0\0\0\0')
        s = self.start()
        st, state = s.request('GET', '/api/state')
        errors = {e['name']: e['error'] for e in state['images']}
        self.assertIn('c.bmp and c.png would share the annotation files c.asf/.pts', errors['c.png'])
        self.assertEqual(errors['a.png'], '')
        before = au.tree(self.dir)
        for name in ('c.png', 'c.bmp'):
            st, r = s.request('PUT', '/api/annotation/' + name, {'points': [[0, 0], [1, 1], [1, 0]], 'version': 'none'})
            self.assertEqual(st, 409, name)
            self.assertIn('rename one', r['error'])
        self.assertEqual(au.tree(self.dir), before)

    def test_two_tabs_saving_one_image(self):
        s = self.start()
        p1 = [[10, 10], [50, 10], [50, 50]]
        p2 = [[20, 20], [60, 20], [60, 60]]
        # Both tabs opened c.png before either saved ("none").
        st, r = s.request('PUT', '/api/annotation/c.png', {'points': p1, 'version': 'none'})
        self.assertEqual(st, 200, r)
        v1 = r['version']
        saved = au.tree(self.dir)
        st, r = s.request('PUT', '/api/annotation/c.png', {'points': p2, 'version': 'none'})
        self.assertEqual(st, 409)
        self.assertIn('saved elsewhere', r['error'])
        self.assertEqual(au.tree(self.dir), saved)
        # The first tab goes on from its version; then the second, stale, is refused again.
        st, r = s.request('PUT', '/api/annotation/c.png', {'points': p2, 'version': v1})
        self.assertEqual(st, 200)
        st, r2 = s.request('PUT', '/api/annotation/c.png', {'points': p1, 'version': v1})
        self.assertEqual(st, 409)
        self.assert_files('c', p2, (200, 150))
        # A change by another program also makes a version stale.
        st, cur = s.request('GET', '/api/annotation/c.png')
        with open(os.path.join(self.dir, 'c.pts'), 'a') as f:
            f.write('\n')
        st, r = s.request('PUT', '/api/annotation/c.png', {'points': p1, 'version': cur['version']})
        self.assertEqual(st, 409)

    def test_malformed_existing_annotations_are_never_overwritten(self):
        bad = {'a.asf': '58\n0 0 0.5\n', 'b.pts': 'version: 1\nn_points: 2\n{\n1 2\n}\n'}
        for name, text in bad.items():
            with open(os.path.join(self.dir, name), 'w') as f:
                f.write(text)
        # c holds a good 3-point annotation: the template.
        with open(os.path.join(self.dir, 'c.pts'), 'w') as f:
            f.write('version: 1\nn_points: 3\n{\n1 1\n2 2\n3 3\n}\n')
        before = au.tree(self.dir)
        s = self.start()
        st, state = s.request('GET', '/api/state')
        errors = {e['name']: e['error'] for e in state['images']}
        self.assertIn('a.asf', errors['a.png'])
        self.assertIn('a.asf:2:', errors['a.png'])  # file and line
        self.assertIn('b.pts', errors['b.png'])
        self.assertEqual(errors['c.png'], '')
        self.assertEqual(state['template']['num_points'], 3)
        for name in ('a.png', 'b.png'):
            st, r = s.request('GET', '/api/annotation/' + name)
            self.assertIsNone(r['points'])
            st, r = s.request('PUT', '/api/annotation/' + name, {'points': [[1, 1], [2, 2], [3, 3]], 'version': r['version']})
            self.assertEqual(st, 409)
            self.assertIn('cannot be read', r['error'])
            self.assertIn('not overwritten', r['error'])
        self.assertEqual(au.tree(self.dir), before)
        code, out, err = s.stop()
        self.server = None
        self.assertIn('a.asf', err)  # reported at start too

    def test_malformed_template(self):
        cases = [('{"points": 4, "paths": [{"points": [0, 1, 2, 9]}]}', 'path 0 names landmark 9, outside [0, 3]'),
                 ('{"points": 3, "names": ["a"]}', '1 names for 3 points'),
                 ('{"points": 2, "paths": [{"points": [0]}]}', 'landmark 1 is in no path'),
                 ('{"points": 3, "colour": 1}', 'unknown key "colour"'),
                 ('{"points": ', 'not valid JSON')]
        for text, message in cases:
            with open(os.path.join(self.dir, 'aam-template.json'), 'w') as f:
                f.write(text)
            before = au.tree(self.dir)
            r = au.run_tool(self.dir, '--port', '0')
            self.assertEqual(r.returncode, 1, text)
            self.assertIn('aam-template.json: ' + message, r.stderr)
            self.assertEqual(au.tree(self.dir), before)

    def test_read_only_folder(self):
        prefix = []
        if os.geteuid() == 0:  # root writes anywhere: run the server as nobody
            prefix = ['setpriv', '--reuid=65534', '--regid=65534', '--clear-groups']
            probe = subprocess.run(prefix + [au.tool('aam-annotate'), '--help'], capture_output=True)
            if probe.returncode != 0:
                self.skipTest('running as root, and nobody cannot run %s (its directory is private): '
                              'root would write the read-only folder anyway' % au.tool('aam-annotate'))
        os.chmod(self.dir, 0o555)
        before = au.tree(self.dir)
        s = self.start(prefix=prefix)
        st, state = s.request('GET', '/api/state')
        self.assertFalse(state['writable'])
        self.assertTrue(any('read-only' in w for w in state['warnings']), state['warnings'])
        st, r = s.request('PUT', '/api/annotation/a.png', {'points': [[1, 1], [2, 2], [3, 3]], 'version': 'none'})
        self.assertEqual(st, 403)
        self.assertIn('read-only', r['error'])
        self.assertEqual(au.tree(self.dir), before)

    def test_requests_outside_the_folder(self):
        outside = os.path.join(self.tmp, 'outside.png')
        au.write_png(outside, 40, 30, 9)
        os.symlink(outside, os.path.join(self.dir, 'link.png'))
        secret = os.path.join(self.tmp, 'secret.asf')
        with open(secret, 'w') as f:
            f.write('secret\n')
        os.symlink(secret, os.path.join(self.dir, 'c.asf'))  # an annotation pointing out
        os.symlink('a.png', os.path.join(self.dir, 'inside.png'))  # stays in: allowed
        s = self.start()
        st, state = s.request('GET', '/api/state')
        names = [e['name'] for e in state['images']]
        self.assertNotIn('link.png', names)
        self.assertIn('inside.png', names)
        self.assertTrue(any('link.png' in w and 'out of the folder' in w for w in state['warnings']))
        c = [e for e in state['images'] if e['name'] == 'c.png'][0]
        self.assertIn('symbolic link', c['error'])
        before = au.tree(self.tmp)
        for target in ['/api/image/link.png', '/api/image/../../etc/passwd', '/api/image/..%2F..%2Fetc%2Fpasswd',
                       '/api/image/%2e%2e%2f%2e%2e%2fetc%2fpasswd', '/api/image/%2Fetc%2Fpasswd', '/api/image//etc/passwd',
                       '/api/image/..', '/api/image/%2e%2e', '/../../../etc/passwd', '/%2e%2e/%2e%2e/etc/passwd',
                       '/api/annotation/..%2Fsecret.asf', '/api/image/a.png%00.txt', '/api/image/' + outside,
                       'http://127.0.0.1:%d/../outside.png' % s.port, '/api/image/..%5c..%5cetc%5cpasswd']:
            st, body = raw_get(s.port, target)
            self.assertIn(st, (400, 403, 404), target)
            self.assertNotIn(b'root:', body, target)
            self.assertNotIn(b'secret', body, target)
        st, body = s.request('GET', '/api/image/inside.png')
        self.assertEqual(st, 200)
        with open(os.path.join(self.dir, 'a.png'), 'rb') as f:
            self.assertEqual(body, f.read())
        for target in ['/api/annotation/..%2F..%2Foutside.png', '/api/annotation/%2Ftmp%2Fx.png', '/api/annotation/c.png']:
            st, r = s.request('PUT', target, {'points': [[1, 1], [2, 2], [3, 3]], 'version': 'none'})
            self.assertIn(st, (400, 404, 409), target)
        self.assertEqual(au.tree(self.tmp), before)
        with open(secret) as f:
            self.assertEqual(f.read(), 'secret\n')

    def test_names_that_need_escaping(self):
        names = ['x%41.png', 'sp ace.png', 'h#a.png', 'q?.png', '\u00e9t\u00e9.png', 'plus+.png', "it's.png"]
        for i, n in enumerate(names):
            au.write_png(os.path.join(self.dir, n), 30 + i, 20, i)
        s = self.start()
        for i, n in enumerate(names):
            path = urllib.parse.quote(n, safe='')
            st, body = s.request('GET', '/api/image/' + path)
            self.assertEqual(st, 200, n)
            with open(os.path.join(self.dir, n), 'rb') as f:
                self.assertEqual(body, f.read(), n)
            st, r = s.request('PUT', '/api/annotation/' + path, {'points': [[1, 1], [2, 2], [3, 3]], 'version': 'none'})
            self.assertEqual(st, 200, (n, r))
            stem = os.path.splitext(n)[0]
            self.assertEqual(au.read_asf(os.path.join(self.dir, stem + '.asf'))[1], n)
        st, r = s.request('GET', '/api/image/xA.png')  # not the name x%41.png decoded twice
        self.assertEqual(st, 404)

    def test_bad_requests(self):
        s = self.start('--max-body', '65536')
        before = au.tree(self.dir)
        st, r = s.request('PUT', '/api/annotation/a.png', raw=b' ' * 200000, headers={'Content-Type': 'application/json'})
        self.assertEqual(st, 413)
        self.assertIn('above the limit of 65536', r['error'])
        # Refused unread: 100 MB sent after the headers does not reach the server's memory.
        def peak_rss_kb():
            with open('/proc/%d/status' % s.proc.pid) as f:
                return int([l for l in f if l.startswith('VmHWM:')][0].split()[1])
        peak = peak_rss_kb()
        c = http.client.HTTPConnection('127.0.0.1', s.port, timeout=30)
        c.putrequest('PUT', '/api/annotation/a.png')
        c.putheader('Content-Type', 'application/json')
        c.putheader('Content-Length', str(100 << 20))
        c.endheaders()
        try:
            for _ in range(100):
                c.send(b' ' * (1 << 20))
            status = c.getresponse().status
        except (BrokenPipeError, ConnectionResetError):
            status = 413  # the server answered and closed before the body was sent
        c.close()
        self.assertEqual(status, 413)
        self.assertLess(peak_rss_kb() - peak, 20 << 10)
        st, r = s.request('GET', '/api/state', raw=b' ' * 200000)  # a GET's body too
        self.assertEqual(st, 413)
        c = http.client.HTTPConnection('127.0.0.1', s.port, timeout=30)
        c.putrequest('PUT', '/api/annotation/a.png')
        c.putheader('Content-Type', 'application/json')
        c.putheader('Transfer-Encoding', 'chunked')
        c.endheaders()
        c.send(b'2\r\n{}\r\n0\r\n\r\n')
        resp = c.getresponse()
        self.assertEqual(resp.status, 411)
        self.assertIn(b'Content-Length', resp.read())
        c.close()
        cases = [
            (b'{"points": [[1, 2]', 'malformed JSON'),
            (b'\xff\xfe{}', 'malformed JSON'),
            (b'[1, 2, 3]', 'expected {"points"'),
            (b'{"points": [[1, 2], [3, "x"]], "version": "none"}', 'point 1 must be [x, y]'),
            (b'{"points": [[1, 2, 3]], "version": "none"}', 'point 0 must be [x, y]'),
            (b'{"points": [[1, 2]]}', 'missing "version"'),
            (b'{"points": [], "version": "none"}', '0 points'),
            (b'{"points": [[1e999, 2]], "version": "none"}', 'malformed JSON'),
        ]
        for body, message in cases:
            st, r = s.request('PUT', '/api/annotation/a.png', raw=body, headers={'Content-Type': 'application/json'})
            self.assertEqual(st, 400, body)
            self.assertIn(message, r['error'], body)
        st, r = s.request('PUT', '/api/annotation/a.png', raw=b'{}', headers={'Content-Type': 'text/plain'})
        self.assertEqual(st, 415)
        st, r = s.request('PUT', '/api/annotation/nope.png', {'points': [[1, 1]], 'version': 'none'})
        self.assertEqual(st, 404)
        self.assertIn("no image 'nope.png'", r['error'])
        # Other hosts (DNS rebinding) and other sites' pages are refused.
        st, body = raw_get(s.port, '/api/state', host='attacker.example:%d' % s.port)
        self.assertEqual(st, 403)
        st, r = s.request('PUT', '/api/annotation/a.png', {'points': [[1, 1], [2, 2], [3, 3]], 'version': 'none'},
                          headers={'Origin': 'http://attacker.example'})
        self.assertEqual(st, 403)
        st, r = s.request('POST', '/api/frames', {'frames': [1]})
        self.assertEqual(st, 400)
        self.assertIn('not a video', r['error'])
        self.assertEqual(au.tree(self.dir), before)
        # Listening on 127.0.0.1 only (/proc/net/tcp: address:port in hex, state 0A = LISTEN).
        listening = set()
        for name in ('/proc/net/tcp', '/proc/net/tcp6'):
            if os.path.exists(name):
                with open(name) as f:
                    for line in f.readlines()[1:]:
                        local, state = line.split()[1], line.split()[3]
                        if state == '0A' and int(local.split(':')[1], 16) == s.port:
                            listening.add(local.split(':')[0])
        self.assertEqual(listening, {'0100007F'})
        st, state = s.request('GET', '/api/state')  # still serving
        self.assertEqual(st, 200)


class VideoTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.mkdtemp(prefix='aam-annotate-video-')

    def tearDown(self):
        shutil.rmtree(self.tmp)

    def test_frames_from_a_video(self):
        video = os.path.join(self.tmp, 'clip.avi')
        # 150 px wide: BGR rows of 450 bytes, padded to 452 by GStreamer (the stride is honoured).
        au.make_video(video, frames=25, width=150, height=100)  # 10 fps: one frame a second is every 10th
        s = au.Server(video)
        try:
            frames = os.path.join(self.tmp, 'clip.frames')
            self.assertEqual(sorted(os.listdir(frames)), ['frame_00000.png', 'frame_00010.png', 'frame_00020.png'])
            st, state = s.request('GET', '/api/state')
            self.assertEqual(state['video']['every'], 10)
            self.assertEqual(state['video']['frames_decoded'], 25)
            self.assertEqual((state['images'][0]['width'], state['images'][0]['height']), (150, 100))
            # videotestsrc's ball starts white at the centre of a black frame.
            w, h, ch, rows = au.read_png(os.path.join(frames, 'frame_00000.png'))
            self.assertEqual((w, h), (150, 100))
            self.assertTrue(all(v > 200 for v in rows[50][75 * ch:75 * ch + 3]), rows[50][75 * ch:75 * ch + 3])
            for x, y in [(3, 3), (146, 3), (3, 96), (146, 96)]:
                self.assertTrue(all(v < 40 for v in rows[y][x * ch:x * ch + 3]), (x, y))
            st, r = s.request('POST', '/api/frames', {'frames': [7, 99]})
            self.assertEqual(st, 200)
            self.assertEqual(r['added'], ['frame_00007.png'])
            self.assertEqual(r['missing'], [99])
            self.assertIn('frame_00007.png', os.listdir(frames))
            st, r = s.request('PUT', '/api/annotation/frame_00007.png', {'points': [[1, 2], [3, 4], [150, 100]], 'version': 'none'})  # the corner is inside
            self.assertEqual(st, 200, r)
        finally:
            s.stop()
        self.assertEqual(sorted(os.listdir(os.path.dirname(video))), ['clip.avi', 'clip.frames'])
        picked = os.path.join(self.tmp, 'picked')
        au.Server(video, '--frames', '3,5', '--frames-dir', picked).stop()
        self.assertEqual(sorted(os.listdir(picked)), ['frame_00003.png', 'frame_00005.png'])
        from_uri = os.path.join(self.tmp, 'from_uri')  # a URI, not a path
        au.Server('file://' + video, '--frames', '4', '--frames-dir', from_uri).stop()
        self.assertEqual(os.listdir(from_uri), ['frame_00004.png'])
        with open(os.path.join(picked, 'frame_00003.png'), 'rb') as a, open(os.path.join(frames, 'frame_00000.png'), 'rb') as b:
            self.assertNotEqual(a.read(), b.read())  # frames differ (the ball moves)

    def test_a_video_that_cannot_be_decoded(self):
        bad = os.path.join(self.tmp, 'broken.mp4')
        with open(bad, 'wb') as f:
            f.write(os.urandom(4096))
        r = au.run_tool(bad)
        self.assertEqual(r.returncode, 1, r.stderr)
        self.assertIn('broken.mp4: cannot be decoded', r.stderr)
        self.assertEqual(os.listdir(self.tmp), ['broken.mp4'])  # no frames folder left behind
        r = au.run_tool(os.path.join(self.tmp, 'missing.mp4'))
        self.assertEqual(r.returncode, 1)
        self.assertIn('missing.mp4: no such file', r.stderr)
        r = au.run_tool(bad, '--every', '0')
        self.assertEqual(r.returncode, 1)
        self.assertIn('--every', r.stderr)


if __name__ == '__main__':
    unittest.main(verbosity=2)
