"""The Python module against the command line and against itself: the same pixels for the same
seed, overrides and dictionaries as scene files, progress, Ctrl-C, the GIL released while it
renders, farm parts that merge to one machine's image, and bad input as clear errors (fuzz)."""

import os
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import OpenEXR
import pytest

import nulltrack

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "scenes"
CLOUD = SCENES / "cloud_vdb.toml"
FIRE_VDB = SCENES / "assets" / "fire_res96_f40.vdb"
CLI = Path(os.environ.get("NULLTRACK_BIN", ROOT / "target" / "release" / "nulltrack"))
SMALL = {"camera.resolution": [48, 32]}


def read_exr(path):
    """The beauty of an EXR as (height, width, 3), read by OpenEXR (not by nulltrack)."""
    with OpenEXR.File(str(path), separate_channels=True) as f:
        ch = f.channels()
        return np.stack([ch[c].pixels for c in "RGB"], axis=-1).astype(np.float32)


def cli(*args):
    return subprocess.run([str(CLI), *map(str, args)], capture_output=True, text=True)


def test_a_python_render_has_the_cli_pixels_for_the_same_seed(tmp_path):
    out = tmp_path / "cli.exr"
    done = cli("render", CLOUD, "--spp", 4, "--res", "48x32", "--seed", 7, "-o", out, "--no-png")
    assert done.returncode == 0, done.stderr
    r = nulltrack.render(CLOUD, spp=4, seed=7, resolution=(48, 32))
    assert r.image.shape == (32, 48, 3) and r.image.dtype == np.float32
    assert r.image.mean() > 0
    np.testing.assert_array_equal(r.image, read_exr(out))
    # Another seed gives other pixels (the comparison can fail).
    other = nulltrack.render(CLOUD, spp=4, seed=8, resolution=(48, 32))
    assert not np.array_equal(other.image, r.image)


def test_a_bare_vdb_is_framed_as_the_cli_frames_it(tmp_path):
    out = tmp_path / "fire.exr"
    done = cli("render", FIRE_VDB, "--spp", 2, "--res", "40x40", "-o", out, "--no-png")
    assert done.returncode == 0, done.stderr
    scene = nulltrack.Scene(FIRE_VDB)
    assert "temperature" in scene.framing and scene.framing in done.stderr
    r = nulltrack.render(scene, spp=2, resolution=(40, 40))
    np.testing.assert_array_equal(r.image, read_exr(out))


def test_overrides_and_a_dict_are_the_scene_file_with_those_keys():
    text = CLOUD.read_text()
    import tomllib

    table = tomllib.loads(text)
    table["camera"]["resolution"] = [48, 32]
    table["medium"]["density_scale"] = 3.0
    from_dict = nulltrack.Scene.from_dict(table, path=CLOUD)
    by_overrides = nulltrack.Scene(CLOUD, overrides={**SMALL, "medium.density_scale": 3.0})
    assert from_dict.resolution == by_overrides.resolution == (48, 32)
    a = nulltrack.render(from_dict, spp=2)
    b = nulltrack.render(by_overrides, spp=2)
    c = nulltrack.render(CLOUD, spp=2, overrides=SMALL)
    np.testing.assert_array_equal(a.image, b.image)
    assert not np.array_equal(a.image, c.image)
    # A nested dict sets each of its keys; a Scene's overrides make a new scene.
    nested = nulltrack.Scene(CLOUD, overrides={"camera": {"resolution": (48, 32)}, "medium.density_scale": 3})
    np.testing.assert_array_equal(nulltrack.render(nested, spp=2).image, a.image)
    again = nulltrack.Scene(CLOUD).with_overrides({**SMALL, "medium.density_scale": np.float64(3.0)})
    np.testing.assert_array_equal(nulltrack.render(again, spp=2).image, a.image)


def test_layers_variance_and_threads():
    scene = nulltrack.Scene(
        SCENES / "fire.toml", overrides={**SMALL, "film.layers": ["sun_direct", "emission_indirect", "depth"]}
    )
    one = nulltrack.render(scene, spp=4, threads=1)
    two = nulltrack.render(scene, spp=4, threads=2)
    np.testing.assert_array_equal(one.image, two.image)
    layers = one.layers
    assert set(layers) == {"A", "sun_direct", "emission_indirect", "depth"}
    assert layers["A"].shape == (32, 48) and layers["depth"].shape == (32, 48)
    assert layers["sun_direct"].shape == (32, 48, 3)
    assert -1e-6 <= layers["A"].min() and layers["A"].max() <= 1 + 1e-6 and layers["A"].max() > 0
    assert layers["emission_indirect"].max() > 0
    var = one.variance
    assert var.shape == (32, 48, 3) and (var >= 0).all() and var.max() > 0
    assert one.spp == 4


def test_progress_is_told_every_pass_and_a_raising_callback_stops_the_render(tmp_path):
    seen = []
    r = nulltrack.render(CLOUD, spp=6, pass_spp=2, overrides=SMALL, progress=seen.append)
    assert [p["pass"] for p in seen] == [1, 2, 3] and seen[-1]["passes"] == 3
    assert [p["spp"] for p in seen] == [2, 4, 6] and r.passes == [(1, 3)]

    def stop(p):
        if p["pass"] == 2:
            raise ValueError("enough")

    out = tmp_path / "stopped.exr"
    with pytest.raises(ValueError, match="enough"):
        nulltrack.render(CLOUD, spp=40, pass_spp=1, overrides=SMALL, output=out, progress=stop)
    # What was asked to be written holds the passes finished (it stops after the one in flight).
    merged = nulltrack.merge([out])
    assert merged.passes[0][0] == 1 and 2 <= merged.passes[0][1] < 40


def test_ctrl_c_stops_after_the_pass_in_flight_and_keeps_what_was_rendered(tmp_path):
    out = tmp_path / "interrupted.exr"

    def interrupt(p):
        # A SIGINT as the terminal sends it, while the render is surely running.
        if p["pass"] == 3:
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(KeyboardInterrupt):
        nulltrack.render(CLOUD, spp=3000, pass_spp=1, overrides=SMALL, output=out, progress=interrupt)
    held = nulltrack.merge([out]).passes
    assert held[0][0] == 1 and 3 <= held[0][1] < 3000


def test_the_gil_is_released_while_passes_render():
    counts = []
    counter = [0]
    stop = threading.Event()

    def count():
        while not stop.is_set():
            counter[0] += 1

    t = threading.Thread(target=count)
    t.start()
    try:
        # The callback runs on the calling thread between passes; the counter must move
        # while a pass renders, which it cannot if the render holds the GIL.
        nulltrack.render(CLOUD, spp=6, pass_spp=2, overrides={"camera.resolution": [160, 100]},
                         progress=lambda p: counts.append(counter[0]))
    finally:
        stop.set()
        t.join()
    assert len(counts) == 3
    assert counts[-1] - counts[0] > 10000, counts


def test_farm_parts_merge_to_the_whole_render(tmp_path):
    kw = dict(spp=5, pass_spp=1, overrides=SMALL)
    whole = nulltrack.render(CLOUD, passes=(1, 5), **kw)
    parts = []
    for k in (2, 1):
        p = tmp_path / f"part{k}.exr"
        r = nulltrack.render(CLOUD, part=(k, 2), output=p, **kw)
        assert r.path == p and p.exists() and (tmp_path / f"part{k}.partial.exr").exists()
        parts.append(p)
    merged = nulltrack.merge(parts, output=tmp_path / "merged.exr")
    assert merged.passes == [(1, 5)] and merged.spp == 5
    np.testing.assert_allclose(merged.image, whole.image, rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(read_exr(tmp_path / "merged.exr"), merged.image)


def test_save_then_resume_continues_the_render(tmp_path):
    first = nulltrack.render(CLOUD, spp=2, pass_spp=1, overrides=SMALL)
    first.save(tmp_path / "first.exr")
    assert (tmp_path / "first.partial.exr").exists()
    np.testing.assert_array_equal(read_exr(tmp_path / "first.exr"), first.image)
    resumed = nulltrack.render(CLOUD, spp=4, pass_spp=1, overrides=SMALL, resume=tmp_path / "first.exr")
    assert resumed.passes == [(1, 4)] and resumed.spp == 4
    whole = nulltrack.render(CLOUD, spp=4, pass_spp=1, overrides=SMALL)
    np.testing.assert_allclose(resumed.image, whole.image, rtol=1e-5, atol=1e-7)


def test_learn_writes_the_pilots_majorant(tmp_path):
    m = tmp_path / "pilot.ntmaj"
    nulltrack.learn(CLOUD, m, passes=2, resolution=(24, 16))
    assert m.stat().st_size > 0
    r = nulltrack.render(CLOUD, spp=2, overrides={**SMALL, "render.majorant.load": m})
    assert r.image.mean() > 0


def test_a_corrupt_vdb_is_an_error_naming_it_and_the_interpreter_lives(tmp_path):
    bad = tmp_path / "broken.vdb"
    data = FIRE_VDB.read_bytes()
    bad.write_bytes(data[: len(data) // 3])
    with pytest.raises(nulltrack.Error, match="broken.vdb"):
        nulltrack.render(bad, spp=1, resolution=(16, 16))
    missing = tmp_path / "missing.vdb"
    with pytest.raises(nulltrack.Error, match="missing.vdb"):
        nulltrack.Scene(missing)
    shutil.copy(FIRE_VDB, tmp_path / "fine.vdb")
    with pytest.raises(nulltrack.Error, match="no grid named 'nope'"):
        nulltrack.Scene(tmp_path / "fine.vdb", grid="nope")
    assert nulltrack.render(tmp_path / "fine.vdb", spp=1, resolution=(16, 16)).image.shape == (16, 16, 3)


# Bad arguments: each a clear exception (nulltrack.Error names the key or flag; a wrong
# Python type is a TypeError or OverflowError), never a crash of the interpreter.
FUZZ = [
    (dict(overrides={"camera.fov": "wide"}), nulltrack.Error, "camera.fov"),
    (dict(overrides={"camera.fov": -5.0}), nulltrack.Error, "fov"),
    (dict(overrides={"camera.resolution": [0, 10]}), nulltrack.Error, "resolution"),
    (dict(overrides={"medium.density_scale": float("nan")}), nulltrack.Error, "density_scale"),
    (dict(overrides={"no_such_table.key": 1}), nulltrack.Error, "no_such_table"),
    (dict(overrides={"camera..fov": 1}), nulltrack.Error, "camera..fov"),
    (dict(overrides={"camera.fov": object()}), TypeError, "camera.fov"),
    (dict(overrides={"camera.fov": 2**80}), TypeError, "64 bits"),
    (dict(overrides={3: 1}), TypeError, "not a string"),
    (dict(overrides={"camera.fov": None}), TypeError, "NoneType"),
    (dict(overrides={"camera.eye": [[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[1]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]}), TypeError, "nested"),
    (dict(spp=0), nulltrack.Error, "spp"),
    (dict(spp=-1), OverflowError, ""),
    (dict(resolution=(100000, 100000)), nulltrack.Error, "resolution"),
    (dict(passes=(3, 2)), nulltrack.Error, "--passes 3..2"),
    (dict(passes=(1, 2), part=(1, 2)), nulltrack.Error, "one of them"),
    (dict(part=(3, 2)), nulltrack.Error, "--part 3/2"),
    (dict(threads=5000), nulltrack.Error, "threads"),
    (dict(resume="/nonexistent/x.exr"), nulltrack.Error, "x.exr"),
    (dict(output="/nonexistent/dir/x.exr"), nulltrack.Error, "x.exr"),
    (dict(output="x.png"), nulltrack.Error, "name it .exr"),
    (dict(display_server="nohost"), nulltrack.Error, "display_server"),
    (dict(max_depth=10**9), nulltrack.Error, "max_depth"),
]


@pytest.mark.parametrize("kwargs,kind,says", FUZZ, ids=[str(k) for k, _, _ in FUZZ])
def test_bad_arguments_are_clear_errors(kwargs, kind, says):
    with pytest.raises(kind) as e:
        nulltrack.render(CLOUD, **{"spp": 1, **kwargs})
    assert says in str(e.value)


@pytest.mark.parametrize(
    "scene,kind,says",
    [
        (42, TypeError, "expected a nulltrack.Scene"),
        ({"camera": {"fov": "x"}}, nulltrack.Error, "camera"),
        ({"density": 3}, nulltrack.Error, "density"),
        (SCENES / "missing.toml", nulltrack.Error, "missing.toml"),
        (SCENES, nulltrack.Error, "not a regular file"),
    ],
)
def test_bad_scenes_are_clear_errors(scene, kind, says):
    with pytest.raises(kind, match=says):
        nulltrack.render(scene, spp=1)


def test_the_vdb_checker_refuses_bad_usage_and_bad_files(tmp_path):
    import sys

    bad = tmp_path / "cut.vdb"
    bad.write_bytes(FIRE_VDB.read_bytes()[:5000])
    done = subprocess.run([sys.executable, "-m", "nulltrack._check", "check-vdb", str(bad)], capture_output=True, text=True)
    assert done.returncode == 1 and "cut.vdb" in done.stderr, done.stderr

    done = subprocess.run([sys.executable, "-m", "nulltrack._check", "check-vdb"], capture_output=True, text=True)
    assert done.returncode == 2 and "usage" in done.stderr
    done = subprocess.run(
        [sys.executable, "-m", "nulltrack._check", "check-vdb", str(FIRE_VDB), "--grid"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2 and "--grid NAME" in done.stderr, done.stderr
    done = subprocess.run(
        [sys.executable, "-m", "nulltrack._check", "check-vdb", str(FIRE_VDB), "--grid", "density"],
        capture_output=True,
    )
    assert done.returncode == 0
