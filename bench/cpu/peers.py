"""What the CPU peer benchmarks (render_peers.py, iso_peers.py) share: their
common options, and the facts every measurement they print carries."""
import argparse
import datetime
import os
import platform
import subprocess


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
