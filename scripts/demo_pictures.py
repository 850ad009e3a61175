#!/usr/bin/python3
"""Composes scripts/demo's pictures from svo-render's PNG frames: a labelled contact sheet and a
side-by-side animation.

  /usr/bin/python3 scripts/demo_pictures.py sheet -o SHEET.png [--title TEXT] [--crop-ref IMG ...]
      --row HEADING LABEL=IMG [LABEL=IMG ...] [--row HEADING LABEL=IMG ...]
  /usr/bin/python3 scripts/demo_pictures.py anim -o ANIM.png|ANIM.gif --frames N [--start K]
      --left LABEL=PATTERN --right LABEL=PATTERN [--left-stats S.json] [--right-stats S.json]
      [--title TEXT] [--crop] [--fps F]

sheet: one row per --row, the tiles left to right in the order given, each with its LABEL under
it and the row's HEADING above the row. All tiles must have one size (W x H after the crop).
The layout is fixed, so the size is known in advance (tests/cli/demo_pictures_test.py checks it):
  width  = C * W                      C = the longest row's tile count
  height = T + R * (26 + H + 24)      R = rows; 26 px heading band, 24 px label band;
                                      T = 40 px title band with --title, else 0
--crop-ref IMG ...: crop every tile to the bounding box of the pixels of IMG (the union over the
images given) that differ from --background, plus --margin pixels, clipped to the frame. Use the
finest level's render: coarser levels are clipped to the same window.

anim: frame k shows PATTERN % (start + k) of the left and of the right sequence next to each
other (PATTERN as svo-render numbers its outputs: OUT_%04d.png), both in one crop window (--crop:
the union bounding box of every frame of both sides, plus --margin), under a 44 px band with the
side's LABEL, lambda and drawn level (from svo-render's --stats, one JSON object per frame, when
given) and the frame number. Size: (2 * W + 4) x (T + 44 + H), 4 px gap between the halves, T as
above. Every frame carries its number, so no two frames are identical (Pillow merges identical
consecutive frames into one, which would change the frame count). The last frame is held 1 s.

Why an animated PNG (APNG, Pillow 9.4's PNG writer with save_all): the point of the animation is
to see whether the picture pops, and APNG is lossless 24-bit colour, so what moves is the render,
not palette quantisation or dithering noise (GIF has 256 colours per frame; an MP4 needs ffmpeg
and a lossy codec). Browsers (Firefox, Chrome, Safari) and most image viewers play it; a viewer
that does not shows its first frame. ANIM.gif writes a GIF instead (adaptive palette per frame).

Text uses DejaVu Sans (fonts-dejavu-core, in scripts/setup; also a dependency of
python3-matplotlib) and falls back to Pillow's built-in font with a warning.

Errors: "demo_pictures error: FILE: reason" on stderr and the exit codes of the svo tools:
1 bad arguments, 2 a file cannot be read or written (e.g. a missing frame), 3 a file is not a
readable image or the sizes differ. Outputs are written to a temporary file and renamed into
place, so a failed run leaves no output.
"""
import argparse
import json
import math
import os
import sys
import tempfile

import numpy as np
from PIL import Image, ImageDraw, ImageFont, UnidentifiedImageError

EXIT_USAGE, EXIT_IO, EXIT_INVALID = 1, 2, 3
TITLE_H = 40  # sheet and anim title band (only with --title)
HEAD_H = 26  # sheet: row heading band above each row
LABEL_H = 24  # sheet: tile label band under each row
ANIM_HEAD_H = 44  # anim: label band above the frames (two lines)
ANIM_GAP = 4  # anim: gap between the two halves
BAND = (28, 28, 32)
TEXT = (235, 235, 235)
DIM = (150, 150, 160)
FONT_PATH = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"
BOLD_PATH = "/usr/share/fonts/truetype/dejavu/DejaVuSans-Bold.ttf"


class Failure(Exception):
    def __init__(self, code, where, reason):
        super().__init__(f"{where}: {reason}" if where else reason)
        self.code = code


_fonts = {}


def font(size, bold=False):
    key = (size, bold)
    if key not in _fonts:
        try:
            _fonts[key] = ImageFont.truetype(BOLD_PATH if bold else FONT_PATH, size)
        except OSError:
            if not _fonts:
                print(f"demo_pictures: warning: {FONT_PATH} not found (fonts-dejavu-core); "
                      "using Pillow's built-in font", file=sys.stderr)
            _fonts[key] = ImageFont.load_default()
    return _fonts[key]


def parse_rgb(text):
    try:
        v = [int(x) for x in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 3 or any(c < 0 or c > 255 for c in v):
        raise Failure(EXIT_USAGE, "", f"--background needs r,g,b with 0..255 each, got '{text}'")
    return tuple(v)


def label_file(spec, what):
    label, sep, path = spec.partition("=")
    if not sep or not path:
        raise Failure(EXIT_USAGE, "", f"{what} needs LABEL=FILE, got '{spec}'")
    return label, path


def load(path):
    """The image at path as an RGB uint8 array (H, W, 3)."""
    if not os.path.isfile(path):
        raise Failure(EXIT_IO, path, "cannot open: no such file")
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("RGB"))
    except (UnidentifiedImageError, OSError, SyntaxError) as e:
        raise Failure(EXIT_INVALID, path, f"not a readable image ({e})")


def same_size(images, paths):
    h, w = images[0].shape[:2]
    for a, p in zip(images, paths):
        if a.shape[:2] != (h, w):
            raise Failure(EXIT_INVALID, p, f"size {a.shape[1]}x{a.shape[0]} differs from {w}x{h} of {paths[0]}")
    return w, h


def crop_box(images, background, margin):
    """Union bounding box (x0, y0, x1, y1) of the pixels differing from background, plus margin,
    clipped to the frame; the whole frame when no pixel differs."""
    h, w = images[0].shape[:2]
    mask = np.zeros((h, w), bool)
    bg = np.array(background, np.uint8)
    for a in images:
        mask |= (a != bg).any(axis=2)
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return 0, 0, w, h
    return (max(0, int(xs.min()) - margin), max(0, int(ys.min()) - margin),
            min(w, int(xs.max()) + 1 + margin), min(h, int(ys.max()) + 1 + margin))


def text_centered(draw, box, text, fnt, fill):
    x0, y0, x1, y1 = box
    l, t, r, b = draw.textbbox((0, 0), text, font=fnt)
    draw.text((x0 + (x1 - x0 - (r - l)) / 2 - l, y0 + (y1 - y0 - (b - t)) / 2 - t), text, font=fnt, fill=fill)


def text_left(draw, x, box_y0, box_y1, text, fnt, fill):
    l, t, r, b = draw.textbbox((0, 0), text, font=fnt)
    draw.text((x - l, box_y0 + (box_y1 - box_y0 - (b - t)) / 2 - t), text, font=fnt, fill=fill)


def save_atomic(path, save):
    """Runs save(tmp) on a temporary file next to path, then renames it into place."""
    d = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=d)
    except OSError as e:
        raise Failure(EXIT_IO, path, f"cannot create a file ({e.strerror})")
    os.close(fd)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the output the usual mode
        save(tmp)
        os.replace(tmp, path)
    except OSError as e:
        raise Failure(EXIT_IO, path, f"cannot write ({e.strerror or e})")
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def sheet(args):
    bg = parse_rgb(args.background)
    rows = []
    for row in args.row:
        if len(row) < 2:
            raise Failure(EXIT_USAGE, "", "--row needs a HEADING and at least one LABEL=IMG")
        rows.append((row[0], [label_file(s, "--row") for s in row[1:]]))
    paths = [p for _, tiles in rows for _, p in tiles]
    images = [load(p) for p in paths]
    w, h = same_size(images, paths)
    box = (0, 0, w, h)
    if args.crop_ref:
        refs = [load(p) for p in args.crop_ref]
        rw, rh = same_size(refs, args.crop_ref)
        if (rw, rh) != (w, h):
            raise Failure(EXIT_INVALID, args.crop_ref[0], f"size {rw}x{rh} differs from the tiles' {w}x{h}")
        box = crop_box(refs, bg, args.margin)
    tw, th = box[2] - box[0], box[3] - box[1]
    cols = max(len(tiles) for _, tiles in rows)
    title_h = TITLE_H if args.title else 0
    row_h = HEAD_H + th + LABEL_H
    out = Image.new("RGB", (cols * tw, title_h + len(rows) * row_h), BAND)
    draw = ImageDraw.Draw(out)
    if args.title:
        text_left(draw, 10, 0, TITLE_H, args.title, font(20, bold=True), TEXT)
    it = iter(images)
    for r, (heading, tiles) in enumerate(rows):
        y = title_h + r * row_h
        text_left(draw, 8, y, y + HEAD_H, heading, font(15, bold=True), TEXT)
        for c, (label, _) in enumerate(tiles):
            a = next(it)[box[1]:box[3], box[0]:box[2]]
            out.paste(Image.fromarray(a), (c * tw, y + HEAD_H))
            text_centered(draw, (c * tw, y + HEAD_H + th, (c + 1) * tw, y + row_h), label, font(14), TEXT)
        for c in range(1, cols):  # thin separators between the columns, in the label band only
            draw.line([(c * tw, y + HEAD_H + th + 4), (c * tw, y + row_h - 4)], fill=DIM)
    save_atomic(args.output, lambda tmp: out.save(tmp, format="PNG", optimize=True))
    print(f"demo_pictures: wrote {args.output} ({out.width}x{out.height}, {len(rows)} rows of "
          f"{tw}x{th} tiles)")


def read_stats(path, count):
    if not path:
        return None
    try:
        with open(path) as f:
            lines = [ln for ln in f if ln.strip()]
    except OSError as e:
        raise Failure(EXIT_IO, path, f"cannot open ({e.strerror})")
    try:
        stats = [json.loads(ln) for ln in lines]
    except json.JSONDecodeError as e:
        raise Failure(EXIT_INVALID, path, f"not svo-render --stats JSON lines ({e})")
    if len(stats) < count:
        raise Failure(EXIT_INVALID, path, f"{len(stats)} frames of statistics, need {count}")
    return stats


def side_text(stats, frame):
    """Line 2 of a side's band: lambda and, for discrete, the level drawn."""
    if stats is None:
        return ""
    s = stats[frame]
    # Truncated, not rounded, to 2 decimals: lambda 5.4999 reads 5.49 next to "level 5" (discrete
    # rounds half up, so a shown x.50 always means level x+1).
    lam = math.floor(float(s.get("lambda", 0)) * 100 + 1e-9) / 100
    text = f"\u03bb {lam:.2f}"
    if s.get("transition") == "discrete" and "drawn_level" in s:
        text += f"  \u2192 level {s['drawn_level']}"
    return text


def anim(args):
    if args.frames < 1:
        raise Failure(EXIT_USAGE, "", "--frames needs a positive count")
    if args.start < 0:
        raise Failure(EXIT_USAGE, "", "--start needs a count >= 0")
    if args.fps <= 0:
        raise Failure(EXIT_USAGE, "", "--fps needs a positive number")
    ext = os.path.splitext(args.output)[1].lower()
    if ext not in (".png", ".apng", ".gif"):
        raise Failure(EXIT_USAGE, "", f"-o must name a .png (APNG) or .gif file, got '{args.output}'")
    sides = []
    for spec, stats_path in ((args.left, args.left_stats), (args.right, args.right_stats)):
        label, pattern = label_file(spec, "--left/--right")
        try:
            names = [pattern % (args.start + k) for k in range(args.frames)]
        except (TypeError, ValueError):
            raise Failure(EXIT_USAGE, "", f"the pattern '{pattern}' needs one integer field like %04d")
        sides.append([label, names, stats_path])
    frames = [[load(p) for p in names] for _, names, _ in sides]
    for side in sides:
        side[2] = read_stats(side[2], args.start + args.frames)
    all_paths = sides[0][1] + sides[1][1]
    w, h = same_size(frames[0] + frames[1], all_paths)
    bg = parse_rgb(args.background)
    box = crop_box(frames[0] + frames[1], bg, args.margin) if args.crop else (0, 0, w, h)
    tw, th = box[2] - box[0], box[3] - box[1]
    title_h = TITLE_H if args.title else 0
    size = (2 * tw + ANIM_GAP, title_h + ANIM_HEAD_H + th)
    out = []
    for k in range(args.frames):
        im = Image.new("RGB", size, BAND)
        draw = ImageDraw.Draw(im)
        if args.title:
            text_left(draw, 10, 0, TITLE_H, args.title, font(18, bold=True), TEXT)
        for s, (label, _, stats) in enumerate(sides):
            x = s * (tw + ANIM_GAP)
            im.paste(Image.fromarray(frames[s][k][box[1]:box[3], box[0]:box[2]]), (x, title_h + ANIM_HEAD_H))
            mid = title_h + ANIM_HEAD_H // 2
            text_left(draw, x + 8, title_h + 2, mid, label, font(15, bold=True), TEXT)
            text_left(draw, x + 8, mid, title_h + ANIM_HEAD_H - 2, side_text(stats, args.start + k), font(13), TEXT)
        counter = f"{k + 1}/{args.frames}"
        cl, _, cr, _ = draw.textbbox((0, 0), counter, font=font(12))
        text_left(draw, size[0] - 8 - (cr - cl), title_h + 2, title_h + ANIM_HEAD_H // 2, counter, font(12), DIM)
        out.append(im)
    ms = 1000.0 / args.fps
    durations = [int(round(ms))] * (args.frames - 1) + [max(int(round(ms)), 1000)]
    if ext == ".gif":
        out = [f.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE) for f in out]
        fmt = "GIF"
    else:
        fmt = "PNG"

    def save(tmp):
        out[0].save(tmp, format=fmt, save_all=True, append_images=out[1:], duration=durations, loop=0)

    save_atomic(args.output, save)
    print(f"demo_pictures: wrote {args.output} ({size[0]}x{size[1]}, {args.frames} frames at "
          f"{args.fps:g} fps, {'APNG' if fmt == 'PNG' else 'GIF'})")


class Parser(argparse.ArgumentParser):
    def error(self, message):
        print(f"demo_pictures error: {message}. See 'scripts/demo_pictures.py --help'", file=sys.stderr)
        sys.exit(EXIT_USAGE)


def main(argv):
    p = Parser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
               epilog=__doc__.split("\n\n", 1)[1])
    sub = p.add_subparsers(dest="mode", required=True, parser_class=Parser)
    s = sub.add_parser("sheet", help="labelled contact sheet")
    s.add_argument("-o", "--output", required=True)
    s.add_argument("--row", nargs="+", action="append", required=True, metavar="HEADING_OR_LABEL=IMG")
    s.add_argument("--title")
    s.add_argument("--crop-ref", nargs="+", metavar="IMG")
    s.add_argument("--margin", type=int, default=12)
    s.add_argument("--background", default="0,0,0")
    a = sub.add_parser("anim", help="side-by-side animation (APNG or GIF)")
    a.add_argument("-o", "--output", required=True)
    a.add_argument("--left", required=True, metavar="LABEL=PATTERN")
    a.add_argument("--right", required=True, metavar="LABEL=PATTERN")
    a.add_argument("--left-stats")
    a.add_argument("--right-stats")
    a.add_argument("--frames", type=int, required=True)
    a.add_argument("--start", type=int, default=0)
    a.add_argument("--fps", type=float, default=12.0)
    a.add_argument("--title")
    a.add_argument("--crop", action="store_true")
    a.add_argument("--margin", type=int, default=12)
    a.add_argument("--background", default="0,0,0")
    args = p.parse_args(argv)
    if args.margin < 0:
        p.error("--margin needs a count >= 0")
    try:
        (sheet if args.mode == "sheet" else anim)(args)
    except Failure as e:
        print(f"demo_pictures error: {e}", file=sys.stderr)
        return e.code
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
