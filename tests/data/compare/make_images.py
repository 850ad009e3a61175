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
#   TE = 1/255 each frame) and plus 40 from frame 5 on (a pop: TE_5 = 41/255). Pops: [5].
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
