"""Shared pieces of the aam-annotate tests: test images written without any
imaging library, the server started on a free port, HTTP calls, and the
.asf/.pts readers the expected values are checked with."""
import json
import os
import re
import signal
import struct
import subprocess
import sys
import time
import urllib.error
import urllib.request
import zlib

SKIP = 77


def tool(name):
    d = os.environ.get('AAM_TOOLS_DIR')
    if not d:
        sys.exit('AAM_TOOLS_DIR is not set (run through meson test)')
    return os.path.join(d, name)


def write_png(path, width, height, seed=0):
    """An RGB PNG with a gradient and a bright square whose place depends
    on `seed`, so images differ and flow has something to follow."""
    sx, sy = 10 + (seed * 7) % max(1, width // 2), 10 + (seed * 5) % max(1, height // 2)
    rows = []
    for y in range(height):
        row = bytearray([0])
        for x in range(width):
            inside = sx <= x < sx + width // 4 and sy <= y < sy + height // 4
            row += bytes((255, 255, 255) if inside else ((x * 255) // width, (y * 255) // height, (seed * 40) % 256))
        rows.append(bytes(row))
    raw = b''.join(rows)

    def chunk(kind, data):
        c = kind + data
        return struct.pack('>I', len(data)) + c + struct.pack('>I', zlib.crc32(c) & 0xffffffff)

    png = b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', width, height, 8, 2, 0, 0, 0))
    png += chunk(b'IDAT', zlib.compress(raw, 1)) + chunk(b'IEND', b'')
    with open(path, 'wb') as f:
        f.write(png)


def read_png(path):
    """(width, height, channels, rows of bytes) of an 8-bit non-interlaced
    PNG (grey, RGB or RGBA), undoing the five row filters."""
    with open(path, 'rb') as f:
        data = f.read()
    pos, idat = 8, b''
    while pos < len(data):
        n, = struct.unpack('>I', data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        if kind == b'IHDR':
            w, h, depth, ctype, _, _, interlace = struct.unpack('>IIBBBBB', body)
            assert depth == 8 and interlace == 0, (depth, interlace)
        elif kind == b'IDAT':
            idat += body
        pos += 12 + n
    bpp = {0: 1, 2: 3, 6: 4}[ctype]
    raw, stride = zlib.decompress(idat), w * bpp
    rows, prev, i = [], bytearray(stride), 0
    for _ in range(h):
        kind, line = raw[i], bytearray(raw[i + 1:i + 1 + stride])
        i += 1 + stride
        for x in range(stride):
            a = line[x - bpp] if x >= bpp else 0
            b = prev[x]
            c = prev[x - bpp] if x >= bpp else 0
            if kind == 1:
                line[x] = (line[x] + a) & 255
            elif kind == 2:
                line[x] = (line[x] + b) & 255
            elif kind == 3:
                line[x] = (line[x] + (a + b) // 2) & 255
            elif kind == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[x] = (line[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(line)
        prev = line
    return w, h, bpp, rows


def read_asf(path):
    """[(path, flags, x_rel, y_rel, index, from, to)], host image."""
    rows, host = [], None
    with open(path) as f:
        lines = [l.strip() for l in f if l.strip() and not l.startswith('#')]
    n = int(lines[0])
    for l in lines[1:1 + n]:
        f = l.split()
        rows.append((int(f[0]), int(f[1]), float(f[2]), float(f[3]), int(f[4]), int(f[5]), int(f[6])))
    if len(lines) > 1 + n:
        host = lines[1 + n]
    return rows, host


def read_pts(path):
    with open(path) as f:
        lines = [l.strip() for l in f if l.strip()]
    assert lines[0] == 'version: 1', lines[0]
    n = int(lines[1].split(':')[1])
    assert lines[2] == '{' and lines[3 + n] == '}', lines
    return [tuple(float(v) for v in l.split()) for l in lines[3:3 + n]]


class Server:
    """aam-annotate serving `target` on a free port; stopped by stop() (SIGINT)."""

    def __init__(self, target, *args, prefix=(), timeout=60):
        cmd = list(prefix) + [tool('aam-annotate'), target, '--port', '0'] + list(args)
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.port = None
        deadline = time.time() + timeout
        line = ''
        while time.time() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            m = re.search(r'http://127\.0\.0\.1:(\d+)/', line)
            if m:
                self.port = int(m.group(1))
                break
        if self.port is None:
            self.proc.kill()
            out, err = self.proc.communicate()
            raise RuntimeError('aam-annotate did not start: ' + line + out + err)
        self.base = 'http://127.0.0.1:%d' % self.port

    def request(self, method, path, body=None, headers=None, raw=None):
        """(status, parsed JSON or bytes)."""
        data = raw
        h = dict(headers or {})
        if body is not None:
            data = json.dumps(body).encode()
            h.setdefault('Content-Type', 'application/json')
        req = urllib.request.Request(self.base + path, data=data, method=method, headers=h)
        try:
            with urllib.request.urlopen(req, timeout=60) as r:
                status, payload, ctype = r.status, r.read(), r.headers.get('Content-Type', '')
        except urllib.error.HTTPError as e:
            status, payload, ctype = e.code, e.read(), e.headers.get('Content-Type', '')
        if ctype.startswith('application/json'):
            return status, json.loads(payload)
        return status, payload

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        out, err = self.proc.communicate()
        return self.proc.returncode, out, err


def run_tool(*args, prefix=(), timeout=120):
    return subprocess.run(list(prefix) + [tool('aam-annotate')] + list(args), capture_output=True, text=True,
                          timeout=timeout)


def make_video(path, frames=12, width=160, height=120):
    """An MJPEG AVI from videotestsrc (gstreamer1.0-plugins-base/good)."""
    subprocess.run(['gst-launch-1.0', '-q', 'videotestsrc', 'num-buffers=%d' % frames, 'pattern=ball', '!',
                    'video/x-raw,width=%d,height=%d,framerate=10/1' % (width, height), '!', 'jpegenc', '!',
                    'avimux', '!', 'filesink', 'location=' + path], check=True, capture_output=True, timeout=60)


def tree(folder):
    """{relative path: bytes} of everything under folder."""
    out = {}
    for root, _, files in os.walk(folder):
        for f in files:
            p = os.path.join(root, f)
            if os.path.islink(p):
                out[os.path.relpath(p, folder)] = ('link', os.readlink(p))
            else:
                with open(p, 'rb') as fh:
                    out[os.path.relpath(p, folder)] = fh.read()
    return out
