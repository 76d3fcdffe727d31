"""What the peer benchmarks (bench/cpu/render_peers.py, iso_peers.py and
bench/gpu/render_peers.py) share: their common options, the facts every
measurement they print carries, and the scene `dpprender --scene` writes."""
import argparse
import datetime
import os
import platform
import subprocess

import numpy as np


def arguments(tool):
    """The options both take: the dpp tool's path, threads, repeats, the NIfTI
    volume and the procedural volume's sizes; each adds its own."""
    ap = argparse.ArgumentParser()
    ap.add_argument(tool)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--nifti", default="/usr/share/mricron/templates/ch2better.nii.gz")
    ap.add_argument("--sizes", default="128,256")
    return ap


def facts():
    """device (the CPU's model name), date and commit (of this checkout)"""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    commit = subprocess.run(["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")),
               platform.processor())
    return dict(device=cpu, date=datetime.date.today().isoformat(), commit=commit)


def read_scene(folder):
    """the scalars of scene.txt (a dict), the volume and the transfer
    function (float32 [ntf][4]: r, g, b, kappa) that `dpprender --scene
    FOLDER` wrote"""
    s = {}
    for line in open(os.path.join(folder, "scene.txt")):
        k, *v = line.split()
        s[k] = [float(x) for x in v] if len(v) > 1 else float(v[0])
    vol = np.load(os.path.join(folder, "volume.npy"))
    tf = np.load(os.path.join(folder, "tf.npy")).astype(np.float32)
    return s, vol, tf


def rel_l2(a, ref):
    """relative L2 distance of image a from the reference (float64)"""
    return float(np.linalg.norm(a.astype(np.float64) - ref) / np.linalg.norm(ref))
