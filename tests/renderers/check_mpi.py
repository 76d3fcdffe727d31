"""dpprender-mpi on CPU ranks against dpprender in one process.

For 1, 2, 3, 4 and 8 ranks (oversubscribed: more ranks than cores), the
procedural volume and the MRI head (ch2better.nii.gz from mricron-data,
inflated to a .nii for MPI-IO, and read compressed once) are rendered with
cameras outside the volume (an orbit view and one looking along each axis)
and one inside it, and each image is compared with dpprender's sr image of
the same scene.  Every sample of the split render is the single render's
to the bit (the same positions, the same voxels), so the images differ only
by the reassociation of the over operator's sums and products across
bricks.  The bound, per pixel and channel: both images are sums of at most
n nonnegative terms g_i T_i, each T_i a product of at most n factors, so
each is within gamma(2n + 2P) of the exact value times itself (P bricks
add at most 2P operations in compositing), gamma(m) = m u / (1 - m u), u =
2^-24; the two within twice that of each other:
    |mpi - single| <= 2 gamma(2n + 2P) max(mpi, single)
with n the samples a ray.  Then the errors: a mismatch of options between
ranks, a NaN in one rank's brick, a truncated file, more ranks than voxels,
and a missing file each stop every rank with the cause and the rank
named, within a time limit (never a hang).  Raw big-endian u16 and i16
NIfTI volumes take the MPI-IO path's byte swapping and type choice.

usage: check_mpi.py DPPRENDER DPPRENDER_MPI MPIEXEC
"""
import gzip
import os
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tally import check, finish  # noqa: E402
from renderers.volumes import nifti  # noqa: E402

dpprender, dpprender_mpi, mpiexec = sys.argv[1:4]
HEAD = "/usr/share/mricron/templates/ch2better.nii.gz"
work = tempfile.mkdtemp()
env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", OMPI_MCA_btl="self,vader",
           OMPI_MCA_rmaps_base_oversubscribe="1")
U = 2.0 ** -24


def gamma(m):
    return m * U / (1 - m * U)


def mpirun(n, args, timeout=240):
    return subprocess.run([mpiexec, "--oversubscribe", "-n", str(n), dpprender_mpi, *args], capture_output=True,
                          text=True, timeout=timeout, env=env)


def samples_a_ray(out):
    for line in out.splitlines():
        if "samples a ray" in line:
            return int(line.split(" samples a ray")[0].rsplit(" ", 1)[1])
    return None


def compare(name, volume, camera, ranks, size="48x40"):
    common = [*volume, "--size", size, "--target", "cpu", *camera]
    ref = os.path.join(work, "single.npy")
    single = [a for i, a in enumerate(common) if a != "--composite" and (i == 0 or common[i - 1] != "--composite")]
    r = subprocess.run([dpprender, *single, "--method", "sr", "-o", os.path.join(work, "single.png"), "--npy", ref],
                       capture_output=True, text=True, timeout=240)
    if r.returncode:
        check(f"{name}: dpprender", False, r.stderr)
        return
    n = samples_a_ray(r.stdout)
    a = np.load(ref).astype(np.float64)
    for p in ranks:
        out = os.path.join(work, f"mpi{p}.npy")
        m = mpirun(p, [*common, "-o", os.path.join(work, f"mpi{p}.png"), "--npy", out])
        if m.returncode:
            check(f"{name}: {p} ranks", False, m.stderr[-2000:])
            continue
        b = np.load(out).astype(np.float64)
        bound = 2 * gamma(2 * n + 2 * p) * np.maximum(a, b)
        d = np.abs(a - b)
        worst = float((d / np.maximum(bound, 1e-300)).max())
        rel = float((d / np.maximum(np.maximum(a, b), 1e-30)).max())
        print(f"{name}, {p} ranks: max |mpi - single| {d.max():.3g}, relative {rel:.3g}; "
              f"bound {2 * gamma(2 * n + 2 * p):.3g} relative ({worst:.3g} of it used)")
        check(f"{name}: {p} ranks within the bound", b.shape == a.shape and bool((d <= bound).all()),
              f"max |diff| {d.max():.3g}, {worst:.3g} of the bound")
        check(f"{name}: {p} ranks not blank", a.max() > 0.05 and b.max() > 0.05, f"max {a.max()}, {b.max()}")


ALL = [1, 2, 3, 4, 8]
# the procedural volume: an orbit view, along x, along z, down y (the up
# axis), and from inside
proc = ["--procedural", "40"]
for label, camera, ranks in [("orbit", [], ALL), ("along x", ["--azimuth", "90", "--elevation", "0"], [2, 3]),
                             ("along z", ["--azimuth", "0", "--elevation", "0"], [4]),
                             ("along y", ["--elevation", "90"], [3, 8]),
                             ("inside", ["--eye", "14,22,17", "--azimuth", "200", "--elevation", "-30", "--fov", "70"],
                              [2, 4, 8])]:
    compare(f"procedural 40^3, {label}", proc, camera, ranks)
# skipping (asked for: on the CPU the default is none), each rank's
# occupancy grid over its own brick
compare("procedural 40^3, orbit, skipping over bricks of 4", proc, ["--brick", "4"], [1, 2, 8])
compare("procedural 40^3, inside, skipping over bricks of 8", proc,
        ["--eye", "14,22,17", "--azimuth", "200", "--elevation", "-30", "--fov", "70", "--brick", "8"], [3])
# binary swap is the default for 1, 2, 4 and 8 ranks; direct send for 3, and here for 4 and 8
compare("procedural 40^3, orbit, direct send", proc, ["--composite", "direct"], [4, 8])
compare("procedural 40^3, inside, direct send", proc,
        ["--eye", "14,22,17", "--azimuth", "200", "--elevation", "-30", "--fov", "70", "--composite", "direct"], [8])

if os.path.exists(HEAD):
    nii = os.path.join(work, "head.nii")
    with gzip.open(HEAD) as f, open(nii, "wb") as g:
        g.write(f.read())
    head = ["--volume", nii, "--step", "1", "--tf", "mri"]
    for label, camera, ranks in [("orbit", [], [1, 2, 4, 8]), ("along y", ["--azimuth", "0", "--elevation", "0"], [2]),
                                 ("along x", ["--azimuth", "90", "--elevation", "0"], [3]),
                                 ("along z", ["--elevation", "90"], [4]),
                                 ("inside", ["--eye", "150,180,150", "--azimuth", "10", "--fov", "80"], [4])]:
        compare(f"MRI head (.nii, MPI-IO), {label}", head, camera, ranks)
    compare("MRI head (.nii, MPI-IO), orbit, skipping over bricks of 8", head, ["--brick", "8"], [4])
    compare("MRI head (.nii.gz, inflated per rank), orbit", ["--volume", HEAD, "--step", "1", "--tf", "mri"], [], [3])
else:
    print(f"skipped the MRI head: {HEAD} is missing (mricron-data)")


# a raw big-endian u16 volume (MPI-IO, the bytes swapped per brick), and an
# i16 NIfTI whose only negative voxels lie in the last bricks (the voxel type
# is chosen for the whole volume: f32 on every rank, as in one process)
zz, yy, xx = np.meshgrid(np.arange(16), np.arange(20), np.arange(24), indexing="ij")
field = np.exp(-((xx - 11.5) ** 2 + (yy - 9) ** 2 + (zz - 8) ** 2) / 40.0)
raw = os.path.join(work, "v.raw")
(field * 60000).astype(">u2").tofile(raw)
compare("raw u16 big-endian", ["--raw", raw, "--dims", "24,20,16", "--type", "u16", "--big-endian"], [], [2, 3])
signed = (field * 3000).astype(np.int16)
signed[:, :, 22:] -= 700
nifti(os.path.join(work, "signed.nii"), signed, 4)
compare("i16 NIfTI, negative in the last bricks only", ["--volume", os.path.join(work, "signed.nii")], [], [2, 4])


def fails(name, n, args, *want, mpmd=None):
    cmd = [mpiexec, "--oversubscribe", "-n", str(n), dpprender_mpi, *args]
    if mpmd:
        cmd += [":", "-n", "1", dpprender_mpi, *mpmd]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    except subprocess.TimeoutExpired:
        check(name, False, "hung (no exit within 120 s)")
        return
    ok = r.returncode != 0 and all(w in r.stderr for w in want)
    check(name, ok, f"exit {r.returncode}, stderr: {r.stderr[-1500:]}")


small = ["--size", "16x16", "--target", "cpu", "-o", os.path.join(work, "e.png")]
fails("mismatched options", 1, ["--procedural", "16", "--step", "0.5", *small],
      "rank 1: error: its options differ from rank 0's", "failed on 1 of 2 ranks",
      mpmd=["--procedural", "16", "--step", "0.7", *small])
vol = np.full((16, 16, 16), 1.0, np.float32)
vol[5, 3, 12] = np.nan
nifti(os.path.join(work, "nan.nii"), vol, 16)
fails("a NaN in one rank's brick", 2, ["--volume", os.path.join(work, "nan.nii"), *small],
      "rank 1: error:", "voxel (x 12, y 3, z 5) is NaN", "reading the bricks failed on 1 of 2 ranks (rank 1 first")
nifti(os.path.join(work, "short.nii"), vol * 0, 16, truncate=100)
fails("a truncated file", 3, ["--volume", os.path.join(work, "short.nii"), *small], "short.nii: truncated")
fails("more ranks than voxels", 9, ["--procedural", "2", *small], "9 ranks for a brick of 8 voxels")
compare("procedural 2^3 (a voxel a rank)", ["--procedural", "2"], [], [8], size="16x16")
fails("a missing file", 2, ["--volume", os.path.join(work, "none.nii"), *small], "none.nii: cannot open")
fails("binary swap on 3 ranks", 3, ["--procedural", "16", "--composite", "swap", *small],
      "--composite swap needs a power of two of ranks, not 3")
fails("an option for one process", 2, ["--procedural", "16", "--f64", *small], "--f64 is for one process")
finish()
