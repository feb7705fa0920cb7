"""nulltrack from Python: render a scene (a file, a .vdb framed automatically, or a dict) and
get the image, its variance and its layers as numpy arrays.

    import nulltrack
    r = nulltrack.render("scene.toml", spp=16, overrides={"camera.resolution": [320, 180]})
    r.image            # (height, width, 3) float32, linear Rec.709
    r.variance         # the variance of each pixel's mean
    r.layers["A"]      # alpha, and every [film] layer by its EXR name
    r.save("out.exr")  # the EXR and its partial render (exact sums, for merge and resume)

A farm: `learn` writes the pilot's majorant, each task renders `part=(k, n)` (or
`passes=(first, last)`) into its own output, `merge` joins them into exactly the image one
machine renders. `progress` is called with a dict after every pass; Ctrl-C stops after the
pass in flight (what was asked to be written holds the finished passes) and raises
KeyboardInterrupt. Errors raise `nulltrack.Error` with the command line's message.
"""

from ._native import Error, Render, Scene, __version__, learn, merge, render

__all__ = ["Error", "Render", "Scene", "__version__", "learn", "merge", "render"]
