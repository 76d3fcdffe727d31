"""The kernel cache on a shared machine: it runs only what this user put
there.  Each case plants something in (or makes something of) the cache
folder, runs a program on the CPU, and checks the refusal in --stats, that
the result is right and that what was planted was not used or written
through:

- an entry owned by another user (when this test runs as root, which can
  make one), and one that others can write, are refused and replaced;
- a folder that others can write is not used at all;
- a symbolic link at an entry's path is not followed, and its target is
  untouched; a FIFO there does not block the run;
- an entry whose digest holds but whose object does not load is removed
  and rebuilt; a damaged one is rebuilt;
- entries are 0600, the folder 0700, and every entry's header holds the
  SHA-256 of its bytes (checked here with hashlib).

usage: cache_security.py DPPC EXAMPLES_DIR
"""
import hashlib
import os
import stat
import struct
import subprocess
import sys
import tempfile

import numpy as np

dppc, examples = sys.argv[1], sys.argv[2]
work = tempfile.mkdtemp()
cache = os.path.join(work, "cache")
program = os.path.join(examples, "saxpy.dpp")
x = os.path.join(work, "x.npy")
np.save(x, np.arange(4, dtype=np.float32))
failures, checks = [], 0


def check(what, ok, detail=""):
    global checks
    checks += 1
    if not ok:
        failures.append(f"{what}: {detail}")


def run(env_cache=cache, timeout=60):
    env = dict(os.environ, DPP_CACHE_DIR=env_cache)
    return subprocess.run([dppc, "run", program, "--entry", "saxpy", "2.0", x, x, "--target=cpu", "--stats"],
                          capture_output=True, text=True, timeout=timeout, env=env)


def entries():
    return [os.path.join(cache, f) for f in os.listdir(cache) if f.endswith(".o")]


def right(r):
    return r.returncode == 0 and r.stdout.strip() == "[0, 3, 6, 9]"


r = run()
check("first run", right(r) and "1 miss" in r.stderr, r.stderr)
check("the folder is 0700", stat.S_IMODE(os.stat(cache).st_mode) == 0o700, oct(os.stat(cache).st_mode))
(entry,) = entries()
check("entries are 0600", stat.S_IMODE(os.stat(entry).st_mode) == 0o600, oct(os.stat(entry).st_mode))
raw = open(entry, "rb").read()
magic, key, size, digest = raw[:8], raw[8:40], struct.unpack("<Q", raw[40:48])[0], raw[48:80]
check("the entry's name is its key", os.path.basename(entry) == key.hex() + ".o")
check("the header's digest is the SHA-256 of the bytes", digest == hashlib.sha256(raw[80:]).digest() and
      size == len(raw) - 80)
r = run()
check("second run hits", right(r) and "1 hit" in r.stderr, r.stderr)

# an entry others can write: refused, replaced by this user's own
os.chmod(entry, 0o666)
r = run()
check("a world-writable entry is refused", right(r) and "1 entry refused" in r.stderr, r.stderr)
check("...and replaced by a 0600 one", stat.S_IMODE(os.stat(entry).st_mode) == 0o600)

# another user's entry (root can make one)
if os.geteuid() == 0:
    os.chown(entry, 65534, 65534)
    r = run()
    check("another user's entry is refused", right(r) and "1 entry refused" in r.stderr, r.stderr)
    check("...and replaced by this user's", os.stat(entry).st_uid == 0)
else:
    print("(not root: the other-user entry case needs root to make one; the world-writable case stands in)")

# a symbolic link at the entry's path: not followed, its target untouched
target = os.path.join(work, "precious.txt")
open(target, "w").write("keep me\n")
os.unlink(entry)
os.symlink(target, entry)
r = run()
check("a symbolic link at an entry is refused", right(r) and "1 entry refused" in r.stderr, r.stderr)
check("...its target untouched", open(target).read() == "keep me\n")
check("...and the link replaced by a regular file", stat.S_ISREG(os.lstat(entry).st_mode))

# a FIFO at the entry's path: no hang
os.unlink(entry)
os.mkfifo(entry)
try:
    r = run(timeout=30)
    check("a FIFO at an entry is refused without blocking", right(r) and "1 entry refused" in r.stderr, r.stderr)
except subprocess.TimeoutExpired:
    check("a FIFO at an entry is refused without blocking", False, "the run hung")
    os.unlink(entry)

# an entry whose digest holds but whose bytes are not an object: rebuilt
run()
(entry,) = entries()
raw = open(entry, "rb").read()
junk = bytes(range(256)) * 8
os.chmod(entry, 0o600)
open(entry, "wb").write(raw[:40] + struct.pack("<Q", len(junk)) + hashlib.sha256(junk).digest() + junk)
r = run()
check("an entry that does not load is removed and rebuilt", right(r) and "1 rebuilt" in r.stderr, r.stderr)
r = run()
check("...and the rebuilt one hits", right(r) and "1 hit" in r.stderr, r.stderr)
# a damaged one (a byte flipped)
raw = bytearray(open(entry, "rb").read())
raw[-1] ^= 0xFF
open(entry, "wb").write(bytes(raw))
r = run()
check("a damaged entry is rebuilt", right(r) and "1 rebuilt" in r.stderr, r.stderr)

# a folder others can write is not used at all
shared = os.path.join(work, "shared")
os.mkdir(shared)
os.chmod(shared, 0o777)
r = run(shared)
check("a world-writable folder is not used", right(r) and "writable by everyone" in r.stderr and
      not os.listdir(shared), r.stderr)
if os.geteuid() == 0:
    theirs = os.path.join(work, "theirs")
    os.mkdir(theirs, 0o700)
    os.chown(theirs, 65534, 65534)
    r = run(theirs)
    check("another user's folder is not used", right(r) and "owned by user 65534" in r.stderr and
          not os.listdir(theirs), r.stderr)

for f in failures:
    print("FAIL", f)
print(f"{checks - len(failures)} passed, {len(failures)} failed")
sys.exit(1 if failures else 0)
