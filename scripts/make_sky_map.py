#!/usr/bin/env python3
"""Writes scenes/assets/sunset_sky.exr: a lat-long HDR sky for the environment-map scenes.

Z-up, Blender's orientation (the image's centre column looks along +x): a deep blue zenith
fading to a warm horizon, a low sun (a disc of 1.5 degrees radius, 12 degrees above the
horizon, towards -x+y, its limb darkened) carrying most of the energy, and a dark ground.
1024x512, half floats.
Made once; the EXR is in the repository (run again only to change the sky).
"""
import math
import sys

import Imath
import numpy as np
import OpenEXR

W, H = 1024, 512
out = sys.argv[1] if len(sys.argv) > 1 else "scenes/assets/sunset_sky.exr"

v = (np.arange(H) + 0.5) / H  # 0 at the zenith
u = (np.arange(W) + 0.5) / W
theta = np.pi * v[:, None] * np.ones((1, W))
phi = 2 * np.pi * (u[None, :] - 0.5) * np.ones((H, 1))
# Blender's orientation (Cycles' u = 0.5 - atan2(y, x) / 2pi): the centre column looks along
# +x, u grows clockwise seen from above.
phi = 2 * np.pi * (0.5 - u[None, :]) * np.ones((H, 1))
d = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)

elev = math.radians(12.0)
az = math.radians(40.0)
sun = np.array([-math.cos(elev) * math.cos(az), math.cos(elev) * math.sin(az), math.sin(elev)])

z = d[..., 2]
zenith = np.array([0.10, 0.18, 0.42])
horizon = np.array([0.95, 0.55, 0.30])
t = np.clip(z, 0, 1)[..., None] ** 0.45
sky = horizon * (1 - t) + zenith * t
# A glow around the sun.
cos_sun = d @ sun
sky = sky + np.array([1.2, 0.6, 0.25]) * np.exp((cos_sun - 1) * 12)[..., None] * 0.6
ground = np.array([0.06, 0.05, 0.045])
img = np.where((z >= 0)[..., None], sky, ground)
angle = np.degrees(np.arccos(np.clip(cos_sun, -1, 1)))
disc = angle < 1.5
limb = np.sqrt(np.clip(1 - (angle / 1.5) ** 2, 0, 1))[..., None]
img = np.where(disc[..., None], np.array([2400.0, 1650.0, 1000.0]) * (0.4 + 0.6 * limb), img)

header = OpenEXR.Header(W, H)
half = Imath.Channel(Imath.PixelType(Imath.PixelType.HALF))
header["channels"] = {c: half for c in "RGB"}
header["compression"] = Imath.Compression(Imath.Compression.ZIP_COMPRESSION)
f = OpenEXR.OutputFile(out, header)
f.writePixels({c: img[..., i].astype(np.float16).tobytes() for i, c in enumerate("RGB")})
f.close()
print(f"wrote {out}: {W}x{H}, sun pixels {int(disc.sum())}")
