#!/usr/bin/python3
# Writes the constructed images of the svo-compare golden tests (tests/cli/CMakeLists.txt).
# Run from this folder: /usr/bin/python3 make_images.py. Known answers (hand-computed):
#  a.png, b.png: 32x32 RGB, black background, a 10x10 square of grey 200 at x 5..14 (a) and
#   x 10..19 (b), rows 5..14. Overlap 5x10 = 50 px, union 150: IoU 1/3; 100 pixels differ,
#   each by 200 in all channels: MSE = 100 * (200/255)^2 / 1024, PSNR = 12.2132 dB;
#   mean abs diff = 100 * 200 / (255 * 1024) = 0.0765931.
#  holes.png: a's square with a 2x2 black hole and a detached 1-px fragment: 1 hole, 1 fragment.
#  rgba.png: b's square drawn grey 0 (black!) with alpha 255, alpha 0 elsewhere: coverage comes
#   from alpha, so its IoU with b.png is 1 although its colour equals the background.
#  seq_I_0000..0007.png / seq_R_*.png: 16x16; R is a 4x4 square of grey 120 moving right one
#   pixel per frame on grey 20; I is R plus one grey step per frame everywhere (a smooth drift:
#   TE = 1/255 each frame) and plus 40 from frame 5 on (a pop: TE_5 = 41/255).
#   Stability (docs/BENCHMARKS.md "Metrics"): no pixel is black, so all 256 are covered. R's
#   square moves one column: 4 pixels rise and 4 fall by 100, c_R = 800 / (255 * 256) =
#   0.0122549 per channel mean. I adds 1 everywhere: the rising pixels change by 101, the
#   falling by 99, the other 248 by 1: c_I = 1048 / 65280 = 0.0160539 (= the step S); at frame 5
#   (+41) 4 * 141 + 4 * 59 + 248 * 41 = 10968: c_I = 0.168015. Excess e = c_I - c_R: 248 / 65280 =
#   0.00379902, frame 5 10168 / 65280 = 0.15576. Trend over the 7 values (window 9 cut to the
#   sequence): every window's pairwise slopes are 0 except those with frame 5 (at most 6 of
#   >= 10 pairs, so the median slope is 0) and its levels' median is 248 / 65280, so the
#   residuals are 0 except r_5 = 9920 / 65280 = 0.151961. The spread window (15) covers all 7:
#   median and MAD 0, spread = the floor 0.2/255 = 0.000784314; scores 0 except
#   z_5 = (9920 / 65280) / (0.2 / 255) = 193.75 (the peak). Pops: [5].
from PIL import Image


def square(w, h, x0, y0, x1, y1, v, bg=0):
    im = Image.new("RGB", (w, h), (bg, bg, bg))
    for y in range(y0, y1):
        for x in range(x0, x1):
            im.putpixel((x, y), (v, v, v))
    return im


square(32, 32, 5, 5, 15, 15, 200).save("a.png")
square(32, 32, 10, 5, 20, 15, 200).save("b.png")
h = square(32, 32, 5, 5, 15, 15, 200)
for y in (9, 10):
    for x in (9, 10):
        h.putpixel((x, y), (0, 0, 0))
h.putpixel((25, 25), (200, 200, 200))
h.save("holes.png")
rgba = Image.new("RGBA", (32, 32), (50, 50, 50, 0))
for y in range(5, 15):
    for x in range(10, 20):
        rgba.putpixel((x, y), (0, 0, 0, 255))
rgba.save("rgba.png")
for t in range(8):
    r = square(16, 16, t, 6, t + 4, 10, 120, bg=20)
    r.save("seq_R_%04d.png" % t)
    i = r.point(lambda v, t=t: v + t + (40 if t >= 5 else 0))
    i.save("seq_I_%04d.png" % t)
