"""dpprender on the CPU: the procedural volume, NIfTI (.nii and .nii.gz,
little- and big-endian, scl_slope/scl_inter) and raw volumes, and a clear
error (exit 1, the file or option named) for every bad input.

usage: dpprender_cli.py DPPRENDER
"""
import gzip
import os
import subprocess
import sys
import tempfile

import numpy as np

dpprender = sys.argv[1]
work = tempfile.mkdtemp()
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tally import check, finish  # noqa: E402
from renderers.volumes import nifti  # noqa: E402


def run(*args):
    return subprocess.run([dpprender, "--target", "cpu", "--size", "24x18", *args], capture_output=True, text=True,
                          timeout=300)


def image(args, name):
    out = os.path.join(work, name + ".npy")
    r = run(*args, "-o", os.path.join(work, name + ".png"), "--npy", out)
    if r.returncode != 0:
        check(name, False, r.stderr)
        return None
    check(name + " wrote a PNG", os.path.getsize(os.path.join(work, name + ".png")) > 100)
    return np.load(out)


img = image(["--procedural", "24"], "procedural")
check("procedural: an image", img is not None and img.shape == (18, 24, 3) and np.isfinite(img).all() and np.ptp(img) > 0.01,
      "blank or wrong shape")

# the float64 reference render sees the float32 render's camera, rounded to
# float32 (dpp_round_to: no optimiser may drop the rounding), on both
# targets: the CPU's --f64 image is the interpreter's float64 image, bit
# for bit, and within float32's error of the float32 image
f64_cpu = image(["--procedural", "24", "--f64"], "f64_cpu")
f64_interp = image(["--procedural", "24", "--f64", "--target", "interp"], "f64_interp")
f32_cpu = image(["--procedural", "24"], "f32_cpu")
if f64_cpu is not None and f64_interp is not None and f32_cpu is not None:
    check("--f64 on the CPU equals the interpreter's float64 render", np.array_equal(f64_cpu, f64_interp),
          f"max difference {np.abs(f64_cpu - f64_interp).max():.3g}")
    err = float(np.abs(f32_cpu.astype(np.float64) - f64_cpu).max())
    check("the float32 render is within 1e-5 of the float64 one", 0 < err < 1e-5, f"{err:.3g}")

z, y, x = np.meshgrid(np.arange(10), np.arange(9), np.arange(12), indexing="ij")
u8 = (255 * np.clip(1 - ((x - 5.5) ** 2 + (y - 4) ** 2 + (z - 4.5) ** 2) / 30, 0, 1)).astype(np.uint8)
nifti(os.path.join(work, "a.nii"), u8, 2)
nifti(os.path.join(work, "a.nii.gz"), u8, 2, gz=True)
nifti(os.path.join(work, "big.nii"), u8.astype(np.uint16) * 3, 512, big=True)
u8.tofile(os.path.join(work, "a.raw"))
(u8.astype(np.uint16) * 3).astype(">u2").tofile(os.path.join(work, "big.raw"))
a = image(["--volume", os.path.join(work, "a.nii")], "nii")
b = image(["--volume", os.path.join(work, "a.nii.gz")], "niigz")
c = image(["--raw", os.path.join(work, "a.raw"), "--dims", "12,9,10", "--type", "u8", "--up", "z"], "raw")
d = image(["--volume", os.path.join(work, "big.nii")], "big-endian nii")
e = image(["--raw", os.path.join(work, "big.raw"), "--dims", "12,9,10", "--type", "u16", "--big-endian", "--up", "z"],
          "big raw")
check("a volume renders", a is not None and np.ptp(a) > 0.01, "blank")
check(".nii.gz equals .nii", a is not None and b is not None and np.array_equal(a, b))
check("raw equals .nii (NIfTI: z up)", a is not None and c is not None and np.array_equal(a, c))
check("big-endian u16 NIfTI equals big-endian raw", d is not None and e is not None and np.array_equal(d, e))
# scl_slope and scl_inter: the same physical values, stored differently
f32 = (u8.astype(np.float32) * 2 + 10)
nifti(os.path.join(work, "f.nii"), f32, 16)
nifti(os.path.join(work, "s.nii"), u8, 2, slope=2.0, inter=10.0)
f = image(["--volume", os.path.join(work, "f.nii")], "f32 nii")
s = image(["--volume", os.path.join(work, "s.nii")], "scaled u8 nii")
check("scl_slope/scl_inter honoured", f is not None and s is not None and np.abs(f - s).max() < 1e-5 * max(1, np.abs(f).max()),
      "the scaled u8 volume renders unlike its f32 values")
# anisotropic spacing changes the box
g = image(["--volume", os.path.join(work, "a.nii"), "--distance", "2"], "iso")
nifti(os.path.join(work, "aniso.nii"), u8, 2, spacing=(1, 1, 3))
h = image(["--volume", os.path.join(work, "aniso.nii"), "--distance", "2"], "aniso")
check("voxel spacing changes the image", g is not None and h is not None and np.abs(g - h).max() > 0.01)

# the four methods render the same image (over stops at transmittance 1e-4)
for m in ("tsr", "aor", "over"):
    other = image(["--volume", os.path.join(work, "a.nii"), "--method", m], m)
    err = np.linalg.norm(other - a) / np.linalg.norm(a) if other is not None and a is not None else 1
    check(f"--method {m} renders sr's image", err <= (1e-4 if m == "over" else 2e-6), f"relative L2 {err:.3g}")

# preclassification runs (its image differs: classifying interpolated values
# is not interpolating classified ones unless the transfer function is linear)
r = run("--volume", os.path.join(work, "a.nii"), "--preclassify", "-o", os.path.join(work, "pre.png"))
check("--preclassify", r.returncode == 0 and "an RGBA volume of 17280 bytes (the volume: 1080)" in r.stdout,
      r.stdout + r.stderr)

# a transfer function as CSV and as JSON: the same image; skipping and
# counting leave it unchanged
rows = [[0, 0, 0, 0, 0], [0.3, 0.2, 0.5, 0.9, 0.05], [1, 1, 0.8, 0.2, 0.4]]
open(os.path.join(work, "tf.csv"), "w").write("value,r,g,b,kappa\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
open(os.path.join(work, "tf.json"), "w").write('{"points": %s}' % rows)
tcsv = image(["--volume", os.path.join(work, "a.nii"), "--tf", os.path.join(work, "tf.csv")], "csv tf")
tjson = image(["--volume", os.path.join(work, "a.nii"), "--tf", os.path.join(work, "tf.json")], "json tf")
check("a JSON transfer function renders as its CSV", tcsv is not None and tjson is not None and np.array_equal(tcsv, tjson))
noskip = image(["--volume", os.path.join(work, "a.nii"), "--no-skip"], "no skip")
skip = image(["--volume", os.path.join(work, "a.nii"), "--brick", "8"], "skip")  # asked for: the CPU's default is none
check("--no-skip renders the same image", noskip is not None and a is not None and np.array_equal(noskip, a))
check("skipping over bricks of 8 renders the same image", noskip is not None and skip is not None and
      np.array_equal(noskip, skip))
r = run("--volume", os.path.join(work, "a.nii"), "--count-samples", "--brick", "2", "-o", os.path.join(work, "n.png"))
check("--count-samples prints the samples taken", r.returncode == 0 and "samples taken:" in r.stdout, r.stdout + r.stderr)
# --f64: the renderer compiled in float64, the same volume (the procedural one made in float32)
f64 = image(["--procedural", "24", "--f64"], "procedural f64")
err = float(np.linalg.norm(f64 - img) / np.linalg.norm(f64)) if f64 is not None and img is not None else 1.0
check("--f64 writes a float64 image within float32 rounding of the float32 render",
      f64 is not None and f64.dtype == np.float64 and 0 < err < 1e-5, f"relative L2 {err:.3g}")

pw = image(["--procedural", "24", "--pairwise"], "procedural pairwise")
err = float(np.linalg.norm(pw - img) / np.linalg.norm(img)) if pw is not None and img is not None else 1.0
check("--pairwise renders the image within float32 rounding", pw is not None and err < 1e-5, f"relative L2 {err:.3g}")

# bad inputs
open(os.path.join(work, "text.nii"), "w").write("not a volume at all, but longer than nothing\n" * 10)
nifti(os.path.join(work, "short.nii"), u8, 2, truncate=100)
nan = np.ones((4, 4, 4), np.float32)
nan[2, 1, 3] = np.nan
nifti(os.path.join(work, "nan.nii"), nan, 16)
inf = np.ones((4, 4, 4), np.float32)
inf[1, 2, 0] = -np.inf
nifti(os.path.join(work, "inf.nii"), inf, 16)
open(os.path.join(work, "bad.csv"), "w").write("0,0,0,0,0\n0.5,1,1\n")
open(os.path.join(work, "bad.json"), "w").write('{"points": [[0, 0, 0, 0, 0], [0.5, 1, 1]]}')
open(os.path.join(work, "broken.json"), "w").write('{"points": [[0, 0, 0, 0, 0],')
open(os.path.join(work, "trailing.json"), "w").write('{"points": [[0, 0, 0, 0, 0], [1, 1, 1, 1, 1]]} {"x": 1}')
open(os.path.join(work, "down.json"), "w").write('{"points": [[0.5, 0, 0, 0, 0], [0.2, 1, 1, 1, 1]]}')
# hostile files: what is not a regular file is refused before it is read
# (a FIFO with no writer must not block); compressed streams are inflated
# only as far as the header's voxels, and a stream cut short is damaged
os.mkfifo(os.path.join(work, "fifo.nii"))
nifti(os.path.join(work, "full.nii.gz"), u8, 2, gz=True)
packed = open(os.path.join(work, "full.nii.gz"), "rb").read()
open(os.path.join(work, "notrailer.nii.gz"), "wb").write(packed[:-8])
open(os.path.join(work, "corrupt.nii.gz"), "wb").write(packed[:10] + bytes(range(256)) * 4)
plain = gzip.decompress(packed)
with gzip.open(os.path.join(work, "bomb.nii.gz"), "wb", compresslevel=1) as bomb:
    bomb.write(plain)
    zeros = b"\0" * (64 << 20)
    for _ in range(16):  # 1 GiB of zeros after the voxels, a few MB on disk
        bomb.write(zeros)
    del zeros
# numbers that would leave float32's range inside the renderers: refused
# before rendering, or an image holding inf or NaN refused after it
nifti(os.path.join(work, "tiny.nii"), u8, 2, spacing=(1e-40, 1e-40, 1e-40))
nifti(os.path.join(work, "huge.nii"), u8, 2, spacing=(1e38, 1e38, 1e38))
nifti(os.path.join(work, "infsp.nii"), u8, 2, spacing=(1, float("inf"), 1))
open(os.path.join(work, "k300.csv"), "w").write("0,0,0,0,0\n1,1,1,1,1e300\n")
open(os.path.join(work, "hot.csv"), "w").write("0,3.4e38,3.4e38,3.4e38,2\n1,3.4e38,3.4e38,3.4e38,2\n")
cases = [
    (["--volume", os.path.join(work, "a.nii"), "--density", "1e300"],
     "kappa 0.2 times --density 1e+300 over the voxel spacing 1 is 2e+299 a world unit, beyond float32's range"),
    (["--volume", os.path.join(work, "a.nii"), "--tf", os.path.join(work, "k300.csv")],
     "k300.csv:2: 1e+300 is beyond float32's range"),
    (["--volume", os.path.join(work, "tiny.nii")], "is outside float32's normal range"),
    (["--volume", os.path.join(work, "huge.nii")], "puts the camera 1.94735e+39 from the origin"),
    (["--volume", os.path.join(work, "infsp.nii")], "infsp.nii: the voxel spacing pixdim[2] is inf"),
    (["--volume", os.path.join(work, "a.nii"), "--background", "1e300,0,0"], "--background needs R,G,B, numbers"),
    (["--volume", os.path.join(work, "a.nii"), "--tf", os.path.join(work, "hot.csv")],
     "pixel (7, 2) of the 24x18 image is inf in red"),
    (["--volume", os.path.join(work, "a.nii"), "--tf", os.path.join(work, "hot.csv"), "--target", "interp"],
     "pixel (7, 2) of the 24x18 image is inf in red"),
    (["--volume", os.path.join(work, "a.nii"), "--tf", os.path.join(work, "hot.csv"), "--method", "over"],
     "pixel (7, 2) of the 24x18 image is inf in red"),
    (["--procedural", "16", "--size", "512x512", "--step", "1e-5"],
     "a 512x512 render at --step 1e-05 takes 7.26e+11 samples (2771282 a ray), more than --max-samples 1e+11"),
    (["--procedural", "16", "--max-samples", "1000"], "takes 2.42e+04 samples (56 a ray), more than --max-samples 1e+03"),
    (["--procedural", "16", "--max-samples", "0.5"], "--max-samples needs a number of samples of at least 1"),
    (["--procedural", "16", "--repeat"], "--repeat needs a value"),
    (["--volume", work], f"{work}: not a regular file (a directory)"),
    (["--volume", "/dev/zero"], "/dev/zero: not a regular file (a device)"),
    (["--volume", os.path.join(work, "fifo.nii")], "fifo.nii: not a regular file (a pipe)"),
    (["--raw", os.path.join(work, "fifo.nii"), "--dims", "2,2,2", "--type", "u8"], "fifo.nii: not a regular file"),
    (["--raw", work, "--dims", "2,2,2", "--type", "u8"], "not a regular file (a directory)"),
    (["--volume", os.path.join(work, "notrailer.nii.gz")], "notrailer.nii.gz: damaged compressed data: unexpected end"),
    (["--volume", os.path.join(work, "corrupt.nii.gz")], "corrupt.nii.gz: damaged compressed data"),
    (["--volume", os.path.join(work, "missing.nii")], "missing.nii: cannot open"),
    (["--procedural", "16", "--tf", "/dev/zero"], "--tf /dev/zero: not a regular file (a device)"),
    (["--procedural", "16", "--tf", os.path.join(work, "fifo.nii")], "not a regular file (a pipe)"),
    (["--procedural", "16", "--tf", work], "not a regular file (a directory)"),
    (["--volume", os.path.join(work, "text.nii")], "text.nii: not a NIfTI-1 file"),
    (["--volume", os.path.join(work, "short.nii")], "short.nii: truncated"),
    (["--volume", os.path.join(work, "nan.nii")], "voxel (x 3, y 1, z 2) is NaN"),
    (["--volume", os.path.join(work, "inf.nii")], "voxel (x 0, y 2, z 1) is infinite"),
    (["--raw", os.path.join(work, "a.raw"), "--dims", "12,9,11", "--type", "u8"], "a.raw: 1080 bytes, but 12 x 9 x 11"),
    (["--raw", os.path.join(work, "a.raw"), "--dims", "12,9,10", "--type", "i7"], "unknown voxel type 'i7'"),
    (["--raw", os.path.join(work, "a.raw")], "--raw needs --dims"),
    (["--raw", os.path.join(work, "a.raw"), "--dims", "12,9,10x", "--type", "u8"], "--dims needs X,Y,Z with whole"),
    (["--raw", os.path.join(work, "a.raw"), "--dims", "3037000500,3037000500,1", "--type", "u8"],
     "--dims needs X,Y,Z with whole numbers from 1 to 65536"),
    (["--procedural", "16", "--distance", "0.1"], "--distance must be more than 0.5"),
    (["--procedural", "16", "--fov", "200"], "--fov needs an angle"),
    (["--procedural", "16", "--step", "1e-6"], "--step 1e-06 gives 27712813 samples a ray across this volume"),
    (["--procedural", "16", "--tf", os.path.join(work, "bad.csv")], "bad.csv:2: expected value,r,g,b,kappa"),
    (["--procedural", "16", "--tf", "nosuch"], "--tf nosuch: not a preset"),
    (["--procedural", "16", "--tf", os.path.join(work, "bad.json")], "bad.json:points[1]: expected [value, r, g, b, kappa]"),
    (["--procedural", "16", "--tf", os.path.join(work, "broken.json")], "broken.json: not valid JSON"),
    (["--procedural", "16", "--tf", os.path.join(work, "trailing.json")], "trailing.json: not valid JSON, or text after"),
    (["--procedural", "16", "--tf", os.path.join(work, "down.json")], "down.json:points[1]: values must not decrease"),
    (["--procedural", "16", "--brick", "0"], "--brick needs a size"),
    (["--procedural", "16", "--method", "sr,xyz"], "--method is sr, tsr, aor, over or surface"),
    (["--procedural", "16", "--size", "8x8,0x4"], "--size needs WxH"),
    (["--procedural", "16", "--method", "xyz"], "--method is sr, tsr, aor, over or surface"),
    (["--procedural", "16", "--size", "0x4"], "--size needs WxH"),
    (["--procedural", "1"], "--procedural needs a size"),
    (["--procedural", "16", "--tiles", "3abc"], "--tiles needs a count from 1 to 16384, not '3abc'"),
    (["--procedural", "16", "--size", "99999999999x1"], "--size needs WxH"),
    (["--procedural", "16", "--frames", "2x"], "--frames needs a count"),
    (["--procedural", "16", "--repeat", "-1"], "--repeat needs a count from 0 to 1000"),
    (["--procedural", "16", "--f64", "--texture"], "--f64 and --texture do not go together"),
    (["--procedural", "16", "--target", "interp", "--pairwise"], "pairwise folds are for compiled targets"),
    (["--frobnicate"], "unknown option '--frobnicate'"),
]
for args, message in cases:
    r = run(*args)
    check(f"error {' '.join(args)[-60:]}", r.returncode == 1 and message in r.stderr and "dpprender: error:" in r.stderr,
          f"exit {r.returncode}: {r.stderr.strip()[:300]}")
# --allow-nonfinite writes such an image; --npy follows the PNGs' names
# with --frames and lists; a brick larger than the volume is one brick
r = run("--volume", os.path.join(work, "a.nii"), "--tf", os.path.join(work, "hot.csv"), "--allow-nonfinite",
        "-o", os.path.join(work, "hot.png"), "--npy", os.path.join(work, "hot.npy"))
check("--allow-nonfinite writes an image holding inf", r.returncode == 0 and
      np.isinf(np.load(os.path.join(work, "hot.npy"))).any(), r.stderr[-300:])
r = run("--procedural", "16", "--frames", "2", "-o", os.path.join(work, "orbit.png"), "--npy",
        os.path.join(work, "orbit.npy"))
check("--npy with --frames writes FILE_0000.npy ...", r.returncode == 0 and
      all(os.path.exists(os.path.join(work, f"orbit_{i:04d}.npy")) for i in range(2)), r.stderr[-300:])
r = run("--procedural", "16", "--size", "8x8,4x4", "-o", os.path.join(work, "list.png"), "--npy",
        os.path.join(work, "list.npy"))
check("--npy with a list of sizes writes FILE_sr_WxH.npy", r.returncode == 0 and
      np.load(os.path.join(work, "list_sr_4x4.npy")).shape == (4, 4, 3), r.stderr[-300:])
whole = image(["--procedural", "16", "--brick", "16"], "brick 16")
big = image(["--procedural", "16", "--brick", "1024"], "brick 1024")
check("--brick 1024 on a 16^3 volume renders as one brick of 16", whole is not None and big is not None and
      np.array_equal(whole, big))

# A failed write (the file-size limit stands in for a full disk) leaves the
# PNG and .npy that were there byte for byte; a device is written in place.
import resource
import signal


def limited():
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (300, 300))


png, npy = os.path.join(work, "kept.png"), os.path.join(work, "kept.npy")
first = run("--procedural", "16", "-o", png, "--npy", npy)
kept_png, kept_npy = open(png, "rb").read(), open(npy, "rb").read()
r = subprocess.run([dpprender, "--target", "cpu", "--size", "40x30", "--procedural", "16", "-o", png],
                   capture_output=True, text=True, timeout=300, preexec_fn=limited)
check("a failed PNG write is an error", r.returncode == 1 and "as it was" in r.stderr, r.stderr[-300:])
check("...and the PNG there is as it was", open(png, "rb").read() == kept_png)
r = subprocess.run([dpprender, "--target", "cpu", "--size", "40x30", "--procedural", "16", "-o",
                    os.path.join(work, "other.png"), "--npy", npy],
                   capture_output=True, text=True, timeout=300, preexec_fn=limited)
check("a failed .npy write is an error, the .npy there as it was", r.returncode == 1 and
      open(npy, "rb").read() == kept_npy, r.stderr[-300:])
check("no temporary is left behind", not [f for f in os.listdir(work) if f.startswith(".kept.")])
r = run("--procedural", "16", "-o", "/dev/null")
check("-o /dev/null writes into the device", r.returncode == 0 and os.path.stat.S_ISCHR(os.stat("/dev/null").st_mode),
      r.stderr[-300:])

# 1 GiB of zeros after the voxels in a few MB of file: read no further
# than the voxels, as the process's own peak memory shows (well below the
# 1 GiB that inflating it all would hold, sanitizers included)
child = subprocess.Popen([dpprender, "--target", "cpu", "--size", "24x18", "--volume",
                          os.path.join(work, "bomb.nii.gz"), "-o", os.path.join(work, "bomb.png")],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
_, wait_status, usage = os.wait4(child.pid, 0)
check("a compressed file longer than its voxels renders", os.waitstatus_to_exitcode(wait_status) == 0,
      child.stderr.read().decode()[-300:])
check("...inflating no more than the voxels (peak memory below 700 MB)", usage.ru_maxrss < 700 * 1024,
      f"peak {usage.ru_maxrss // 1024} MB")

finish()
