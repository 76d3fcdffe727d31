"""PyTorch's sort, histogram and boolean-mask filter on the same inputs as
bench/gpu/toolbox.cu (the same generator: uniform floats in [0, 1) from
the same LCG; i32 keys from its raw words), timed the same way: the median
of RUNS runs after 3 warm-up runs, each between CUDA events on the current
stream.  peak_mb is torch.cuda.max_memory_allocated over one more run, the
input included.

CSV: bench,impl,dtype,n,median_ms,gelems,error,peak_mb,note

usage: toolbox_torch.py [--sizes 20,24,28] [--runs 10]
"""
import argparse

import numpy as np
import torch


def lcg_words(n, seed):
    # s = s * 1664525 + 1013904223 (mod 2^32), vectorised by jumping ahead
    a, c = np.uint64(1664525), np.uint64(1013904223)
    out = np.empty(n, dtype=np.uint32)
    s = np.uint64(seed)
    block = 1 << 16
    first = np.empty(min(n, block), dtype=np.uint64)
    for i in range(len(first)):
        s = (s * a + c) & np.uint64(0xffffffff)
        first[i] = s
    # multiplier and increment of 2^16 steps
    A, C = np.uint64(1), np.uint64(0)
    for _ in range(block):
        A, C = (A * a) & np.uint64(0xffffffff), (C * a + c) & np.uint64(0xffffffff)
    cur = first
    for start in range(0, n, block):
        m = min(block, n - start)
        out[start:start + m] = cur[:m].astype(np.uint32)
        cur = (cur * A + C) & np.uint64(0xffffffff)
    return out


def floats(n, seed, skewed=False):
    u = (lcg_words(n, seed) >> 8).astype(np.float32) / np.float32(16777216.0)
    return u ** 8 if skewed else u


def median_ms(f, runs):
    for _ in range(3):
        f()
    torch.cuda.synchronize()
    times = []
    for _ in range(runs):
        a, b = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
        a.record()
        f()
        b.record()
        b.synchronize()
        times.append(a.elapsed_time(b))
    return float(np.median(times))


def peak_mb(f):
    torch.cuda.synchronize()
    torch.cuda.reset_peak_memory_stats()
    f()
    torch.cuda.synchronize()
    return torch.cuda.max_memory_allocated() / 1e6


def emit(bench, impl, dtype, n, ms, err, peak, note=""):
    print(f'{bench},{impl},{dtype},{n},{ms:.4f},{n / ms / 1e6:.3f},{err:.3g},{peak:.1f},"{note}"', flush=True)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--sizes", default="20,24,28")
    p.add_argument("--runs", type=int, default=10)
    a = p.parse_args()
    print(f"# device: {torch.cuda.get_device_name()}; torch {torch.__version__}; {a.runs} timed runs after 3 warm-up runs")
    print("bench,impl,dtype,n,median_ms,gelems,error,peak_mb,note")
    for lg in map(int, a.sizes.split(",")):
        n = 1 << lg
        x = torch.from_numpy(floats(n, 1)).cuda()
        xi = torch.from_numpy(lcg_words(n, 2).view(np.int32)).cuda()
        emit("sort", "torch", "f32", n, median_ms(lambda: torch.sort(x), a.runs), 0, peak_mb(lambda: torch.sort(x)),
             "torch.sort (values and indices)")
        emit("sort", "torch", "i32", n, median_ms(lambda: torch.sort(xi), a.runs), 0, peak_mb(lambda: torch.sort(xi)),
             "torch.sort (values and indices)")
        emit("sort_pairs", "torch", "f32,i32", n, median_ms(lambda: torch.sort(x, stable=True), a.runs), 0,
             peak_mb(lambda: torch.sort(x, stable=True)), "torch.sort(stable=True): keys and the permutation")
        del xi
        x3 = torch.from_numpy(floats(n, 3)).cuda()
        for t, name in ((0.5, "filter_half"), (0.01, "filter_1pct")):
            emit(name, "torch", "f32", n, median_ms(lambda: x3[x3 < t], a.runs), 0, peak_mb(lambda: x3[x3 < t]),
                 "x[x < t]")
        ref = float(np.sum((floats(n, 3).astype(np.float64) ** 2)[floats(n, 3) ** 2 > np.float32(0.25)]))

        def mfr():
            s = x3 * x3
            return s[s > 0.25].sum()
        got = float(mfr())
        emit("map_filter_reduce", "torch", "f32", n, median_ms(mfr, a.runs), abs(got - ref) / abs(ref), peak_mb(mfr),
             "s = x * x; s[s > t].sum()")
        del x3
        for skewed in (False, True):
            xh = torch.from_numpy(floats(n, 4 + skewed, skewed)).cuda()
            for bins in (256, 1 << 16, 1 << 24):
                name = f"hist_{bins}_{'skewed' if skewed else 'uniform'}"
                f = lambda: torch.bincount((xh * bins).to(torch.int32), minlength=bins)  # noqa: E731
                emit(name, "torch", "f32", n, median_ms(f, a.runs), 0, peak_mb(f), "torch.bincount((x * bins).int())")
                if bins == 256:
                    g = lambda: torch.histc(xh, bins=bins, min=0.0, max=1.0)  # noqa: E731
                    emit(name, "torch_histc", "f32", n, median_ms(g, a.runs), 0, peak_mb(g), "torch.histc")
            del xh
        torch.cuda.empty_cache()


if __name__ == "__main__":
    main()
