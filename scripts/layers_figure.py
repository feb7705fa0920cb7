#!/usr/bin/env python3
"""The compositing guide's figures (docs/compositing.md), from EXRs nulltrack wrote (read with OpenEXR's own Python
reader, `pip install openexr numpy`; scripts/setup.sh --tests installs it into
$NULLTRACK_PY_VENV):

  layers_figure.py comp TRANSPARENT.exr OUT.png      plate | smoke (transparent film) | comp
  layers_figure.py layers LAYERED.exr OUT.png        beauty, alpha and the light layers

The comp is `RGB + (1 - A) * plate` (premultiplied `over`) on a plate made here: a sky
gradient over a checkered floor."""
import struct
import sys
import zlib

import numpy as np
import OpenEXR


def read(path):
    """The image part's channels by name, as (height, width) float arrays."""
    with OpenEXR.File(path, separate_channels=True) as f:
        part = f.parts[0]
        return {name: np.array(c.pixels, dtype=np.float32) for name, c in part.channels.items()}


def rgb(ch, layer=None):
    names = ["R", "G", "B"] if layer is None else [f"{layer}.{c}" for c in "RGB"]
    return np.stack([ch[n] for n in names], axis=-1)


def srgb(x):
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def write_png(path, img):
    """An 8-bit sRGB PNG of a linear (height, width, 3) image."""
    data = (srgb(img) * 255 + 0.5).astype(np.uint8)
    h, w, _ = data.shape
    raw = b"".join(b"\0" + data[y].tobytes() for y in range(h))

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.write(chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)))
        f.write(chunk(b"IDAT", zlib.compress(raw, 9)))
        f.write(chunk(b"IEND", b""))


def plate(h, w):
    """A sky gradient over a checkered floor (linear radiance)."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    t = y / h
    sky = np.stack([0.25 + 0.35 * t, 0.35 + 0.35 * t, 0.7 + 0.1 * t], axis=-1)
    check = ((x // 24 + y // 24) % 2)[..., None]
    floor = np.where(check > 0, 0.55, 0.15) * np.array([0.9, 0.8, 0.7], dtype=np.float32)
    return np.where((t > 0.8)[..., None], floor, sky).astype(np.float32)


def side_by_side(panels, gap=4):
    h = max(p.shape[0] for p in panels)
    out = [np.ones((h, gap, 3), np.float32)]
    for p in panels:
        out += [p, np.ones((h, gap, 3), np.float32)]
    return np.concatenate(out, axis=1)


def main():
    kind, src, dst = sys.argv[1:4]
    ch = read(src)
    if kind == "comp":
        fg, a = rgb(ch), ch["A"][..., None]
        bg = plate(*a.shape[:2])
        write_png(dst, side_by_side([bg, fg, fg + (1 - a) * bg]))
    elif kind == "layers":
        a = np.repeat(ch["A"][..., None], 3, axis=-1)
        names = ["sun_direct", "environment_direct", "emission_direct", "emission_indirect"]
        write_png(dst, side_by_side([rgb(ch), a] + [rgb(ch, n) for n in names]))
    else:
        sys.exit(f"unknown figure {kind!r}: comp or layers")


if __name__ == "__main__":
    main()
