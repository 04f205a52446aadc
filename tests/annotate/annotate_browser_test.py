#!/usr/bin/env python3
"""aam-annotate's page in headless Chromium (Debian's chromium and
chromium-driver through python3-selenium): places and drags landmarks,
undoes and redoes, saves, reloads and finds them, checking the .asf/.pts
against the clicks; a stale save shown as an error; a proposal accepted;
a video's frame annotated. Skips (77) only when chromium or chromedriver
is missing."""
import os
import shutil
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import annotate_util as au  # noqa: E402

CHROMIUM = shutil.which('chromium') or shutil.which('chromium-browser')
DRIVER = shutil.which('chromedriver') or ('/usr/bin/chromedriver' if os.path.exists('/usr/bin/chromedriver') else None)
if not CHROMIUM or not DRIVER:
    print('SKIP: needs chromium and chromedriver (Debian: chromium chromium-driver; tools/setup-deps.sh installs them)')
    sys.exit(au.SKIP)
try:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.actions.action_builder import ActionBuilder
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.common.actions.mouse_button import MouseButton
except ImportError as e:
    sys.exit('error: python3-selenium is missing (tools/setup-deps.sh installs it): %s' % e)

# A click lands on a whole CSS pixel: at the fitted scale (about 2.8 canvas
# pixels per image pixel here) that is within 0.5 / scale image pixels.
kClickTolPx = 0.5


def check(cond, what):
    if not cond:
        raise AssertionError(what)
    print('ok:', what)


class Page:
    def __init__(self, driver, base):
        self.d = driver
        self.base = base

    def open(self, fragment=''):
        self.d.get(self.base + '/' + fragment)
        self.wait_idle()

    def js(self, script, *args):
        return self.d.execute_script(script, *args)

    def wait(self, cond, what, timeout=30):
        deadline = time.time() + timeout
        while time.time() < deadline:
            try:
                if cond():
                    return
            except Exception:  # the page is still loading
                pass
            time.sleep(0.05)
        raise AssertionError('timed out waiting for ' + what + '; status: ' + str(self.status()))

    def wait_idle(self):
        self.wait(lambda: self.js('return window.aamAnnotate && aamAnnotate.name() !== null && aamAnnotate.idle()'),
                  'the page to settle')

    def status(self):
        try:
            return self.js('return aamAnnotate.status()')
        except Exception:
            return None

    def client(self, x, y):
        c = self.js('return aamAnnotate.imageToClient(arguments[0], arguments[1])', x, y)
        return int(round(c['x'])), int(round(c['y']))

    def click(self, x, y):
        cx, cy = self.client(x, y)
        a = ActionBuilder(self.d)
        a.pointer_action.move_to_location(cx, cy).click()
        a.perform()

    def drag(self, x0, y0, x1, y1):
        c0, c1 = self.client(x0, y0), self.client(x1, y1)
        a = ActionBuilder(self.d)
        a.pointer_action.move_to_location(*c0).pointer_down()
        a.pointer_action.move_to_location((c0[0] + c1[0]) // 2, (c0[1] + c1[1]) // 2)
        a.pointer_action.move_to_location(*c1).pointer_up()
        a.perform()

    def keys(self, *keys):
        ActionChains(self.d).send_keys(*keys).perform()

    def ctrl(self, key):
        ActionChains(self.d).key_down(Keys.CONTROL).send_keys(key).key_up(Keys.CONTROL).perform()

    def canvas_pixel(self, x, y):
        """The RGB drawn on the canvas under image pixel (x, y), read back
        from the canvas itself (not from the page's own mapping)."""
        cx, cy = self.client(x, y)
        return self.js('''
            const c = document.getElementById('canvas'), r = c.getBoundingClientRect();
            const dpr = window.devicePixelRatio || 1;
            const p = c.getContext('2d').getImageData(Math.floor((arguments[0] - r.left) * dpr),
                                                      Math.floor((arguments[1] - r.top) * dpr), 1, 1).data;
            return [p[0], p[1], p[2]];''', cx, cy)


def close_to(a, b, tol):
    return len(a) == len(b) and all(abs(p[0] - q[0]) <= tol and abs(p[1] - q[1]) <= tol for p, q in zip(a, b))


def files_hold(folder, stem, pts, size, tol):
    rows, host = au.read_asf(os.path.join(folder, stem + '.asf'))
    asf = [(r[2] * size[0], r[3] * size[1]) for r in rows]
    pts_file = au.read_pts(os.path.join(folder, stem + '.pts'))
    return host == stem + '.png' and close_to(asf, pts, tol) and close_to(pts_file, pts, 1e-6 + tol) and \
        close_to(asf, pts_file, 1e-9)


def new_driver(profile):
    o = webdriver.ChromeOptions()
    o.binary_location = CHROMIUM
    for arg in ['--headless=new', '--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage', '--window-size=1200,800',
                '--user-data-dir=' + profile, '--no-first-run', '--disable-extensions', '--force-device-scale-factor=1']:
        o.add_argument(arg)
    return webdriver.Chrome(service=Service(DRIVER), options=o)


def folder_session(page, folder, server):
    W, H = 320, 240
    page.open()
    check(page.js('return aamAnnotate.name()') == 'a.png', 'the first image not annotated is shown')
    # The bright square of a.png (write_png seed 1: x 17..96, y 15..74) is
    # where the page says image pixels are.
    check(page.canvas_pixel(50, 40) == [255, 255, 255] and page.canvas_pixel(150, 150) != [255, 255, 255],
          'image pixels are drawn where imageToClient puts them')
    clicks = [(40.0, 30.0), (280.0, 40.0), (270.0, 200.0), (50.0, 210.0)]
    for x, y in clicks:
        page.click(x, y)
    page.wait_idle()
    check(close_to(page.js('return aamAnnotate.points()'), clicks, kClickTolPx), 'four clicks placed four landmarks')
    page.wait(lambda: os.path.exists(os.path.join(folder, 'a.asf')), 'the automatic save')
    check(files_hold(folder, 'a', clicks, (W, H), kClickTolPx), 'a.asf (relative) and a.pts (pixels) hold the clicks')

    # Zoom (+) and pan (right drag); the image is still drawn where the page
    # maps it: write_png's gradient gives pixel (150, 70) of a.png the colour
    # (150 * 255 // 320, 70 * 255 // 240, 40), drawn unsmoothed when zoomed in.
    before = page.client(150, 70)
    page.keys('+')
    a = ActionBuilder(page.d)
    a.pointer_action.move_to_location(600, 400).pointer_down(button=MouseButton.RIGHT)
    a.pointer_action.move_to_location(560, 370).pointer_up(button=MouseButton.RIGHT)
    a.perform()
    page.wait_idle()
    after = page.client(150, 70)
    check(after != before, 'zoom and pan moved the image on the screen (%s -> %s)' % (before, after))
    check(page.canvas_pixel(150.5, 70.5) == [150 * 255 // 320, 70 * 255 // 240, 40],
          'and image pixel (150, 70) is drawn where the page maps it')
    page.drag(270, 200, 200, 150)
    page.wait_idle()
    moved = [clicks[0], clicks[1], (200.0, 150.0), clicks[3]]
    page.wait(lambda: files_hold(folder, 'a', moved, (W, H), kClickTolPx), 'the save after the drag')
    check(True, 'dragging landmark 2 moved it in the files')

    page.ctrl('z')
    page.wait_idle()
    page.wait(lambda: files_hold(folder, 'a', clicks, (W, H), kClickTolPx), 'the save after undo')
    check(True, 'undo put landmark 2 back, in the page and the files')
    page.ctrl('y')
    page.wait_idle()
    page.wait(lambda: files_hold(folder, 'a', moved, (W, H), kClickTolPx), 'the save after redo')
    check(True, 'redo moved it again')

    page.d.refresh()
    page.wait_idle()
    check(page.js('return aamAnnotate.name()') == 'a.png' and page.js('return aamAnnotate.source()') == 'saved',
          'after a reload the page shows a.png as saved')
    check(close_to(page.js('return aamAnnotate.points()'), moved, kClickTolPx), 'and finds the saved landmarks')

    # Another tab (here: a direct PUT) saves a.png; this page's next save is stale.
    st, cur = server.request('GET', '/api/annotation/a.png')
    other = [[10, 10], [300, 10], [300, 230], [10, 230]]
    st, r = server.request('PUT', '/api/annotation/a.png', {'points': other, 'version': cur['version']})
    check(st == 200, 'the other tab saved')
    page.drag(40, 30, 60, 60)
    page.wait(lambda: 'saved elsewhere' in page.status(), 'the conflict message')
    check('saved elsewhere' in page.status(), 'the stale save shows: ' + page.status())
    check(files_hold(folder, 'a', [tuple(p) for p in other], (W, H), 1e-9), 'the other tab\'s save is not overwritten')

    # Keyboard navigation; the proposal for b.png accepted with Enter.
    page.keys(Keys.ARROW_RIGHT)
    page.wait(lambda: page.js('return aamAnnotate.name()') == 'b.png', 'Right to go to b.png')
    page.wait_idle()
    page.wait(lambda: page.js('return aamAnnotate.source()') == 'proposal', 'the proposal for b.png')
    proposal = page.js('return aamAnnotate.points()')
    check(len(proposal) == 4, 'b.png shows a 4-point proposal (' + page.status() + ')')
    page.drag(proposal[0][0], proposal[0][1], 30, 20)
    page.wait_idle()
    page.wait(lambda: os.path.exists(os.path.join(folder, 'b.asf')), 'the save of b.png')
    expected = [(30.0, 20.0)] + [tuple(p) for p in proposal[1:]]
    check(files_hold(folder, 'b', expected, (W, H), kClickTolPx), 'the proposal with one point dragged was saved')
    page.keys(Keys.ARROW_LEFT)
    page.wait(lambda: page.js('return aamAnnotate.name()') == 'a.png', 'Left to go back to a.png')


def video_session(page, frames_dir):
    page.open()
    check(page.js('return aamAnnotate.name()') == 'frame_00000.png', 'the video\'s first frame is shown')
    clicks = [(20.0, 20.0), (140.0, 25.0), (80.0, 100.0)]
    for x, y in clicks:
        page.click(x, y)
    page.wait_idle()
    check(not os.path.exists(os.path.join(frames_dir, 'frame_00000.asf')), 'no template yet: nothing saved by itself')
    page.keys(Keys.ENTER)
    page.wait(lambda: os.path.exists(os.path.join(frames_dir, 'frame_00000.pts')), 'the save with Enter')
    page.wait_idle()
    check(files_hold(frames_dir, 'frame_00000', clicks, (160, 120), kClickTolPx / 2 + 0.2),
          'frame_00000.asf/.pts hold the clicks')
    check(os.path.exists(os.path.join(frames_dir, 'aam-template.json')), 'the first save defined the template')
    box = page.d.find_element('id', 'frame-number')
    box.send_keys('7')
    page.d.find_element('id', 'add-frame').click()
    page.wait(lambda: page.js('return aamAnnotate.name()') == 'frame_00007.png', 'the picked frame 7')
    check(os.path.exists(os.path.join(frames_dir, 'frame_00007.png')), 'frame 7 was extracted from the video')


def main():
    tmp = tempfile.mkdtemp(prefix='aam-annotate-browser-')
    servers, driver = [], None
    try:
        folder = os.path.join(tmp, 'images')
        os.mkdir(folder)
        for i, name in enumerate(['a.png', 'b.png', 'c.png']):
            au.write_png(os.path.join(folder, name), 320, 240, i + 1)
        with open(os.path.join(folder, 'aam-template.json'), 'w') as f:
            f.write('{"points": 4, "names": ["top left", "top right", "bottom right", "bottom left"],'
                    ' "paths": [{"points": [0, 1, 2, 3], "closed": true}]}\n')
        driver = new_driver(os.path.join(tmp, 'profile'))
        driver.set_script_timeout(30)
        server = au.Server(folder)
        servers.append(server)
        t0 = time.time()
        folder_session(Page(driver, server.base), folder, server)
        print('folder session: %.1f s' % (time.time() - t0))

        video = os.path.join(tmp, 'clip.avi')
        au.make_video(video, frames=25, width=160, height=120)
        vserver = au.Server(video)
        servers.append(vserver)
        t0 = time.time()
        video_session(Page(driver, vserver.base), os.path.join(tmp, 'clip.frames'))
        print('video session: %.1f s' % (time.time() - t0))
        logs = [e for e in driver.get_log('browser') if e.get('level') == 'SEVERE' and '409' not in e.get('message', '')]
        check(not logs, 'no errors in the browser console: %s' % logs)
    finally:
        if driver:
            driver.quit()
        for s in servers:
            code, out, err = s.stop()
            if code != 0:
                print('aam-annotate exited %s: %s' % (code, err))
        shutil.rmtree(tmp, ignore_errors=True)
    print('all browser checks passed')


if __name__ == '__main__':
    main()
