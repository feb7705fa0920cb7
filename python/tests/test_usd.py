"""USD stages written by Pixar's usd-core against the equivalent TOML scene: the volume's
transform, the camera and the up axis mapped as usd-core itself computes them, the same image
within noise, usda, usdc and usdz alike; stages nulltrack cannot render are clear errors."""

import math
import shutil
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdVol

import nulltrack

ROOT = Path(__file__).resolve().parents[2]
FIRE = ROOT / "scenes" / "assets" / "fire_res96_f40.vdb"
SMALL = {"camera.resolution": [64, 48]}
TRANSLATE, ROTATE, SCALE = (1.0, 2.0, 3.0), (10.0, 20.0, 30.0), 1.5


def write_stage(path, vdb="./fire.vdb", camera=True, **change):
    """A Z-up stage: /World (a translate) holding the fire's Volume (rotateXYZ, scale) with
    density and temperature fields, and a camera; `change` breaks one thing."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    world = UsdGeom.Xform.Define(stage, "/World")
    world.AddTranslateOp().Set(Gf.Vec3d(*TRANSLATE))
    vol = UsdVol.Volume.Define(stage, "/World/fire")
    x = UsdGeom.Xformable(vol)
    if "shear" in change:
        m = Gf.Matrix4d(1)
        m.SetRow(1, Gf.Vec4d(0.5, 1, 0, 0))
        x.AddTransformOp().Set(m)
    elif "flat" in change:
        x.AddScaleOp().Set(Gf.Vec3f(1, 1, 0))
    else:
        x.AddRotateXYZOp().Set(Gf.Vec3f(*ROTATE))
        x.AddScaleOp().Set(Gf.Vec3f(SCALE, SCALE, SCALE))
    for name in ["density", "temperature"]:
        if change.get("field3d") == name:
            a = UsdVol.Field3DAsset.Define(stage, f"/World/fire/{name}")
        else:
            a = UsdVol.OpenVDBAsset.Define(stage, f"/World/fire/{name}")
        file = change.get("other_file", vdb) if name == "temperature" else vdb
        if change.get("sampled"):
            # A sequence as Houdini writes it: the file path sampled in time, no default.
            a.GetFilePathAttr().Set(Sdf.AssetPath(file), Usd.TimeCode(1))
        else:
            a.GetFilePathAttr().Set(Sdf.AssetPath(file))
        a.GetFieldNameAttr().Set(name)
        if "index" in change:
            a.GetFieldIndexAttr().Set(change["index"])
        vol.CreateFieldRelationship(name, a.GetPath())
    if camera:
        cam = UsdGeom.Camera.Define(stage, "/World/cam")
        c = UsdGeom.Xformable(cam)
        c.AddTranslateOp().Set(Gf.Vec3d(0.5, -11.0, 1.0))
        c.AddRotateXYZOp().Set(Gf.Vec3f(84.0, 0.0, 4.0))
        cam.GetFocalLengthAttr().Set(35.0)
        cam.GetHorizontalApertureAttr().Set(24.0)
        cam.GetVerticalApertureAttr().Set(18.0)
        if change.get("ortho"):
            cam.GetProjectionAttr().Set(UsdGeom.Tokens.orthographic)
    stage.GetRootLayer().Save()
    return stage


@pytest.fixture
def stage_dir(tmp_path):
    shutil.copy(FIRE, tmp_path / "fire.vdb")
    return tmp_path


def equivalent_toml(d, stage):
    """The bare .vdb's scene with the nodes placed and the camera set as usd-core computes
    them (not by nulltrack's USD reader)."""
    table = tomllib.loads(nulltrack.Scene(d / "fire.vdb", up="z").to_toml())
    for node in table["density"]["nodes"].values():
        if node["kind"] == "vdb":
            node["translate"], node["rotate"], node["scale"] = list(TRANSLATE), list(ROTATE), SCALE
    cam = UsdGeom.Camera(stage.GetPrimAtPath("/World/cam"))
    gf = cam.GetCamera(Usd.TimeCode.Default())
    frustum = gf.frustum
    eye = frustum.position
    table["camera"].update(
        eye=list(eye),
        target=list(eye + frustum.ComputeViewDirection()),
        up=list(frustum.ComputeUpVector()),
        fov=gf.GetFieldOfView(Gf.Camera.FOVVertical),
        resolution=[512, round(512 * 18.0 / 24.0)],
    )
    return table


def test_a_stage_maps_its_transform_camera_and_up_axis_as_usd_core_computes_them(stage_dir):
    stage = write_stage(stage_dir / "fire.usda")
    usd = tomllib.loads(nulltrack.Scene(stage_dir / "fire.usda").to_toml())
    toml = equivalent_toml(stage_dir, stage)
    for key in ["eye", "up", "fov", "resolution"]:
        np.testing.assert_allclose(usd["camera"][key], toml["camera"][key], rtol=1e-5, atol=1e-5, err_msg=key)
    direction = lambda c: np.subtract(c["target"], c["eye"]) / np.linalg.norm(np.subtract(c["target"], c["eye"]))
    np.testing.assert_allclose(direction(usd["camera"]), direction(toml["camera"]), atol=1e-5)
    nodes = [n for n in usd["density"]["nodes"].values() if n["kind"] == "vdb"]
    assert len(nodes) == 2
    for n in nodes:
        np.testing.assert_allclose(n["translate"], TRANSLATE, atol=1e-5)
        np.testing.assert_allclose(n["rotate"], ROTATE, atol=1e-3)
        assert n["scale"] == pytest.approx(SCALE, rel=1e-6)
    assert usd["camera"]["up"][2] > 0.9  # z up, as the stage says
    # The same lights, medium and emission as the bare file's scene.
    for key in ["sun", "environment", "medium", "emission"]:
        assert usd[key] == toml[key], key


def test_a_stage_renders_the_equivalent_toml_scenes_image(stage_dir):
    stage = write_stage(stage_dir / "fire.usda")
    toml = equivalent_toml(stage_dir, stage)
    kw = dict(spp=16, seed=3, overrides=SMALL)
    a = nulltrack.render(stage_dir / "fire.usda", **kw)
    b = nulltrack.render(nulltrack.Scene.from_dict(toml, path=stage_dir / "fire.toml"), **kw)
    assert a.image.mean() > 0.01
    # One seed: the paths coincide but where float rounding of the placement flips a
    # collision; the difference must be within the noise of two independent renders.
    var = a.variance + b.variance
    seen = var > 0
    z2 = ((a.image - b.image) ** 2)[seen] / var[seen]
    assert z2.mean() < 1.0 + 4.0 * math.sqrt(2.0 / seen.sum()), z2.mean()
    # A wrong mapping (the rotation left out) is far outside it.
    toml_unrotated = equivalent_toml(stage_dir, stage)
    for node in toml_unrotated["density"]["nodes"].values():
        if node["kind"] == "vdb":
            node["rotate"] = [0.0, 0.0, 0.0]
    c = nulltrack.render(nulltrack.Scene.from_dict(toml_unrotated, path=stage_dir / "x.toml"), **kw)
    var = a.variance + c.variance
    assert (((a.image - c.image) ** 2)[seen] / np.maximum(var[seen], 1e-12)).mean() > 3.0


def test_usda_usdc_and_usdz_render_the_same_pixels(stage_dir):
    stage = write_stage(stage_dir / "fire.usda", vdb=str(stage_dir / "fire.vdb"))
    stage.Export(str(stage_dir / "fire.usdc"))
    with zipfile.ZipFile(stage_dir / "fire.usdz", "w", compression=zipfile.ZIP_STORED) as z:
        z.write(stage_dir / "fire.usdc", "fire.usdc")
    images = [nulltrack.render(stage_dir / f"fire.{ext}", spp=2, overrides=SMALL).image for ext in ["usda", "usdc", "usdz"]]
    np.testing.assert_array_equal(images[0], images[1])
    np.testing.assert_array_equal(images[0], images[2])


def test_a_time_sampled_file_path_is_relative_to_the_stage(stage_dir, monkeypatch):
    # In usdc: the openusd crate's text parser does not take time-sampled asset paths yet
    # (a clear error, below).
    write_stage(stage_dir / "sampled.usda", sampled=True).Export(str(stage_dir / "sampled.usdc"))
    write_stage(stage_dir / "fire.usda")
    monkeypatch.chdir("/")
    with pytest.raises(nulltrack.Error, match="sampled.usda: not a USD stage nulltrack can read"):
        nulltrack.Scene(stage_dir / "sampled.usda")
    a = nulltrack.render(stage_dir / "sampled.usdc", spp=2, overrides=SMALL)
    b = nulltrack.render(stage_dir / "fire.usda", spp=2, overrides=SMALL)
    np.testing.assert_array_equal(a.image, b.image)


def test_without_a_camera_the_stage_is_framed(stage_dir):
    write_stage(stage_dir / "fire.usda", camera=False)
    scene = nulltrack.Scene(stage_dir / "fire.usda")
    assert "framed" in scene.framing
    r = nulltrack.render(scene, spp=2, overrides=SMALL)
    # Framed: the fire fills the middle of the image, not its edges.
    lum = r.image.sum(axis=2)
    h, w = lum.shape
    assert lum[h // 4 : 3 * h // 4, w // 4 : 3 * w // 4].mean() > lum.mean()


@pytest.mark.parametrize(
    "change,says",
    [
        (dict(no_volume=True), "no volume"),
        (dict(shear=True), "shears"),
        (dict(flat=True), "shears or is not finite"),
        (dict(index=2), "fieldIndex 2"),
        (dict(field3d="temperature"), "not an OpenVDBAsset"),
        (dict(other_file="./other.vdb"), "two files"),
        (dict(ortho=True), "orthographic"),
        (dict(vdb="./missing.vdb"), "missing.vdb"),
    ],
)
def test_stages_nulltrack_cannot_render_are_clear_errors(stage_dir, change, says):
    path = stage_dir / "bad.usda"
    if change.get("no_volume"):
        stage = Usd.Stage.CreateNew(str(path))
        UsdGeom.Xform.Define(stage, "/World")
        stage.GetRootLayer().Save()
    else:
        write_stage(path, **change)
    with pytest.raises(nulltrack.Error, match=says) as e:
        nulltrack.render(path, spp=1, resolution=(8, 8))
    assert "bad.usda" in str(e.value) or "missing.vdb" in str(e.value)
