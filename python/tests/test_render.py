"""dpp.render gives dpprender's images bit for bit: the same camera,
transfer functions, skipping and rounding, on the CPU target."""
import os
import subprocess
import tempfile

import numpy as np
import pytest

import dpp

dpprender = os.environ.get("DPP_DPPRENDER")
needs_dpprender = pytest.mark.skipif(not dpprender, reason="DPP_DPPRENDER (the dpprender binary) not given")


def dpprender_image(*args):
    work = tempfile.mkdtemp()
    out = os.path.join(work, "img.npy")
    subprocess.run([dpprender, "--target", "cpu", *args, "-o", os.path.join(work, "img.png"), "--npy", out],
                   check=True, capture_output=True, timeout=300)
    return np.load(out), work


@needs_dpprender
@pytest.mark.parametrize("method", ["sr", "over", "aor", "tsr"])
def test_procedural_as_dpprender(method):
    """dpprender's procedural volume (its --scene writes it) rendered here
    with the same options gives dpprender's image."""
    scene = os.path.join(tempfile.mkdtemp(), "scene")
    want, _ = dpprender_image("--procedural", "24", "--size", "32x20", "--method", method, "--scene", scene)
    vol = np.load(os.path.join(scene, "volume.npy"))
    got = dpp.render(vol, method, (32, 20), tf="mixing", value_range=(0, 255))
    assert np.array_equal(got, want), f"max difference {np.abs(got - want).max()}"


@needs_dpprender
@pytest.mark.parametrize("method,skip", [("sr", True), ("over", True), ("aor", False), ("tsr", True)])
def test_raw_volume_as_dpprender(method, skip):
    rng = np.random.default_rng(5)
    z, y, x = np.meshgrid(np.arange(11), np.arange(9), np.arange(13), indexing="ij")
    vol = (3000 * np.exp(-((x - 6) ** 2 + (y - 4) ** 2 + (z - 5) ** 2) / 12) + rng.integers(0, 50, x.shape))
    vol = vol.astype(np.uint16)
    path = os.path.join(tempfile.mkdtemp(), "v.raw")
    vol.tofile(path)
    args = ["--raw", path, "--dims", "13,9,11", "--type", "u16", "--size", "36x28", "--method", method, "--tf", "fire",
            "--up", "z", "--azimuth", "50", "--elevation", "-15", "--step", "0.7", "--density", "3",
            "--background", "0.1,0.2,0.3"] + (["--brick", "4"] if skip else ["--no-skip"])
    want, _ = dpprender_image(*args)
    got = dpp.render(vol, method, (36, 28), tf="fire", up="z", azimuth=50, elevation=-15, step=0.7, density=3,
                     background=(0.1, 0.2, 0.3), brick=4 if skip else None)
    assert got.dtype == np.float32 and got.shape == (28, 36, 3)
    assert np.array_equal(got, want), f"max difference {np.abs(got - want).max()}"


def test_render_errors():
    with pytest.raises(TypeError, match="uint8, uint16, float16 or float32"):
        dpp.render(np.zeros((4, 4, 4)), size=(8, 8))
    bad = np.ones((4, 4, 4), np.float32)
    bad[1, 2, 3] = np.nan
    with pytest.raises(ValueError, match="voxel \\(x 3, y 2, z 1\\) is not finite"):
        dpp.render(bad, size=(8, 8))
    with pytest.raises(ValueError, match="method must be"):
        dpp.render(np.ones((4, 4, 4), np.uint8), "mip")
    with pytest.raises(ValueError, match="control points"):
        dpp.render(np.ones((4, 4, 4), np.uint8), tf=[(0.5, 1, 1)])
    hot = [(0, 3.4e38, 3.4e38, 3.4e38, 2), (1, 3.4e38, 3.4e38, 3.4e38, 2)]
    with pytest.raises(ValueError, match="is not finite"):
        dpp.render(np.full((6, 6, 6), 200, np.uint8), size=(8, 8), tf=hot)


def test_brick_choices_give_the_same_image():
    z, y, x = np.meshgrid(np.arange(14), np.arange(12), np.arange(10), indexing="ij")
    vol = np.where((x - 5) ** 2 + (y - 6) ** 2 + (z - 7) ** 2 < 16, 220, 0).astype(np.uint8)
    auto = dpp.render(vol, "sr", (24, 20))  # on the CPU: no skipping, SKIP bound to false
    assert auto.max() > 0
    for brick in (None, 0, 4, 64):
        assert np.array_equal(dpp.render(vol, "sr", (24, 20), brick=brick), auto), brick
    for bad in ("big", -1, 2.5):
        with pytest.raises(ValueError, match="brick is a brick size"):
            dpp.render(vol, "sr", (24, 20), brick=bad)


def test_render_procedural_volume_shape():
    img = dpp.render(np.linspace(0, 1, 8 ** 3, dtype=np.float32).reshape(8, 8, 8), "sr", (16, 12), tf="mri")
    assert img.shape == (12, 16, 3) and np.isfinite(img).all() and img.max() > 0
