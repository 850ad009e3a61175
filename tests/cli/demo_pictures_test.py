#!/usr/bin/python3
"""ctest cli.demo_pictures: scripts/demo_pictures.py on tiny frames that the built svo-render
renders from tests/data/golden_v1_0.svo (4 levels, 0..3).

  /usr/bin/python3 demo_pictures_test.py SVO_RENDER DEMO_PICTURES_PY GOLDEN_SVO WORK_DIR

Checks the layout contract in demo_pictures.py's header (sheet: C*W x T + R*(26 + H + 24) with
T = 40 under --title; anim: (2*W + 4) x (44 + H)), that every tile and every animation half holds
its source frame's pixels, the crop window from a constructed reference image, the frame counts
of the APNG and the GIF, and that a missing frame, a bad pattern and frames of two sizes fail
with a clear message, a non-zero exit status (2, 1, 3) and no output file.
"""
import os
import shutil
import subprocess
import sys

try:
    import numpy as np
    from PIL import Image, ImageSequence
except ImportError as e:
    sys.exit(f"cli.demo_pictures: {sys.executable} lacks numpy or PIL ({e}); "
             "install python3-numpy python3-pil (scripts/setup)")

render, composer, golden, work = sys.argv[1:5]
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)
W, H = 32, 24
failures = []


def check(cond, what):
    if not cond:
        failures.append(what)
        print("FAIL:", what)


def run(cmd, expect_rc=0):
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != expect_rc:
        sys.exit(f"{' '.join(cmd)}\nexit status {p.returncode}, expected {expect_rc}\n"
                 f"stdout:\n{p.stdout}\nstderr:\n{p.stderr}")
    return p


def svo_render(*args):
    run([render, golden, "--width", str(W), "--height", str(H), "-q", *args])


def compose(*args, expect_rc=0):
    return run([sys.executable, composer, *args], expect_rc)


def frame(name):
    return os.path.join(work, name)


def pixels(path):
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


# The frames: levels 1..3 (discrete at integer lambda), lambda 2 -> 3 in 4 steps paper and
# discrete, and a 5-frame dolly (--lod auto) of each with statistics.
svo_render("-o", frame("level.png"), "--frames", "3", "--lod-from", "1", "--lod-to", "3", "--transition", "discrete")
for t in ("paper", "discrete"):
    svo_render("-o", frame(f"{t}.png"), "--frames", "4", "--lod-from", "2", "--lod-to", "3", "--transition", t)
    svo_render("-o", frame(f"dolly_{t}.png"), "--frames", "5", "--path", "dolly", "--lod", "auto",
               "--transition", t, "--stats", frame(f"dolly_{t}.json"))
rows = [
    ["levels", *[f"level {l}={frame(f'level_{l - 1:04d}.png')}" for l in (1, 2, 3)]],
    ["paper", *[f"\u03bb {2 + k / 3:.2f}={frame(f'paper_{k:04d}.png')}" for k in range(4)]],
    ["discrete", *[f"\u03bb {2 + k / 3:.2f}={frame(f'discrete_{k:04d}.png')}" for k in range(4)]],
]
row_args = [a for r in rows for a in ["--row", *r]]

# Sheet, uncropped, with a title: 4 columns (the longest row), 3 rows.
sheet = frame("sheet.png")
compose("sheet", "-o", sheet, "--title", "golden", *row_args)
s = pixels(sheet)
check(s.shape[:2] == (40 + 3 * (26 + H + 24), 4 * W), f"sheet size {s.shape[1]}x{s.shape[0]}, expected "
      f"{4 * W}x{40 + 3 * (26 + H + 24)}")
if s.shape[:2] == (40 + 3 * (26 + H + 24), 4 * W):
    for r, row in enumerate(rows):
        for c, spec in enumerate(row[1:]):
            y, x = 40 + r * (26 + H + 24) + 26, c * W
            check(np.array_equal(s[y:y + H, x:x + W], pixels(spec.split("=", 1)[1])),
                  f"sheet tile row {r} column {c} is not its frame")
    check(s[40:].std() > 0 and (s[40 + 26:40 + 26 + H, :3 * W] > 0).any(), "sheet tiles are empty")
# Without a title the title band goes.
compose("sheet", "-o", frame("sheet_untitled.png"), *row_args)
check(pixels(frame("sheet_untitled.png")).shape[:2] == (3 * (26 + H + 24), 4 * W), "untitled sheet size")

# Crop window from a constructed reference: a white 10x10 square at x 10..19, y 5..14 on black,
# margin 2 -> window x 8..21, y 3..16 (14 x 14); with margin 20 it is clipped to the frame.
ref = np.zeros((H, W, 3), np.uint8)
ref[5:15, 10:20] = 255
Image.fromarray(ref).save(frame("ref.png"))
tiles = [f"a={frame('level_0002.png')}", f"b={frame('paper_0001.png')}"]
compose("sheet", "-o", frame("sheet_crop.png"), "--crop-ref", frame("ref.png"), "--margin", "2", "--row", "h", *tiles)
sc = pixels(frame("sheet_crop.png"))
check(sc.shape[:2] == (26 + 14 + 24, 2 * 14), f"cropped sheet size {sc.shape[1]}x{sc.shape[0]}, expected 28x64")
if sc.shape[:2] == (64, 28):
    check(np.array_equal(sc[26:40, 0:14], pixels(frame("level_0002.png"))[3:17, 8:22]), "cropped tile 0 content")
    check(np.array_equal(sc[26:40, 14:28], pixels(frame("paper_0001.png"))[3:17, 8:22]), "cropped tile 1 content")
compose("sheet", "-o", frame("sheet_crop20.png"), "--crop-ref", frame("ref.png"), "--margin", "20", "--row", "h", *tiles)
check(pixels(frame("sheet_crop20.png")).shape[:2] == (26 + H + 24, 2 * W), "a crop margin past the frame is clipped")

# Animation: 5 frames side by side (discrete left, paper right), APNG, uncropped.
anim_args = ["--frames", "5", "--left", f"discrete={frame('dolly_discrete_%04d.png')}",
             "--left-stats", frame("dolly_discrete.json"), "--right", f"paper={frame('dolly_paper_%04d.png')}",
             "--right-stats", frame("dolly_paper.json")]
apng = frame("dolly.png")
compose("anim", "-o", apng, *anim_args)
with Image.open(apng) as im:
    check(im.format == "PNG" and getattr(im, "is_animated", False), "the animation is not an animated PNG")
    check(im.n_frames == 5, f"APNG has {im.n_frames} frames, expected 5")
    check(im.size == (2 * W + 4, 44 + H), f"APNG size {im.size}, expected {(2 * W + 4, 44 + H)}")
    if im.size == (2 * W + 4, 44 + H):
        for k, f in enumerate(ImageSequence.Iterator(im)):
            a = np.asarray(f.convert("RGB"))
            check(np.array_equal(a[44:, :W], pixels(frame(f"dolly_discrete_{k:04d}.png"))), f"APNG frame {k} left half")
            check(np.array_equal(a[44:, W + 4:], pixels(frame(f"dolly_paper_{k:04d}.png"))), f"APNG frame {k} right half")
# --start and GIF: frames 1..3.
gif = frame("dolly.gif")
compose("anim", "-o", gif, *[a if a != "5" else "3" for a in anim_args], "--start", "1")
with Image.open(gif) as im:
    check(im.format == "GIF" and im.n_frames == 3 and im.size == (2 * W + 4, 44 + H),
          f"GIF {im.format} {im.n_frames} frames {im.size}, expected 3 frames {(2 * W + 4, 44 + H)}")
# Frames past the end of the sequence: frame 5 does not exist.
missing = frame("dolly_discrete_0005.png")  # the left side is read first
out = frame("missing.png")
p = compose("anim", "-o", out, *anim_args, "--start", "1", expect_rc=2)
check(f"demo_pictures error: {missing}: cannot open" in p.stderr, f"missing frame message: {p.stderr!r}")
check(not os.path.exists(out), "a failed run left its output")
# A frame removed from the middle of a sequence, and a missing sheet tile.
os.remove(frame("dolly_discrete_0002.png"))
p = compose("anim", "-o", out, *anim_args, expect_rc=2)
check(f"{frame('dolly_discrete_0002.png')}: cannot open" in p.stderr, f"missing frame message: {p.stderr!r}")
check(not os.path.exists(out), "a failed run left its output")
p = compose("sheet", "-o", out, "--row", "h", f"x={frame('discrete_0009.png')}", expect_rc=2)
check(f"{frame('discrete_0009.png')}: cannot open" in p.stderr, f"missing tile message: {p.stderr!r}")
check(not os.path.exists(out), "a failed run left its output")
# A pattern without a number field, and tiles of two sizes.
p = compose("anim", "-o", out, "--frames", "2", "--left", f"a={frame('ref.png')}", "--right", f"b={frame('ref.png')}",
            expect_rc=1)
check("needs one integer field" in p.stderr, f"bad pattern message: {p.stderr!r}")
Image.new("RGB", (W + 1, H)).save(frame("wide.png"))
p = compose("sheet", "-o", out, "--row", "h", f"a={frame('ref.png')}", f"b={frame('wide.png')}", expect_rc=3)
check(f"{frame('wide.png')}: size {W + 1}x{H} differs" in p.stderr, f"size mismatch message: {p.stderr!r}")
check(not os.path.exists(out), "a failed run left its output")

if failures:
    sys.exit(f"cli.demo_pictures: {len(failures)} check(s) failed")
print("cli.demo_pictures: all checks passed")
