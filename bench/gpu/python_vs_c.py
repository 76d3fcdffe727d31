"""dpp from Python against dpp from C on the GPU: the pipelines of
bench/gpu/python_vs_c.dpp over PyTorch CUDA tensors of 2^LOG2_N float32
elements, timed call by call (each call waits for its kernels), beside the
C API's times for the same entries over the same inputs (python_vs_c,
the C half, run first; its CSV rows are given as C_CSV).  For each entry:
the median and fastest call, Python's time over C's, whether the results
are the same bits (the checksum both take with the program's sum64), the
error against a float64 reference computed by PyTorch, and whether the
result tensor is the one given as out (no copy).
usage: python3 bench/gpu/python_vs_c.py PROGRAM.dpp LOG2_N RUNS C_CSV"""
import sys
import time

import numpy as np
import torch

import dpp


def timed(call, runs):
    call()  # the first call compiles the kernels or loads them from the cache
    ms = []
    for _ in range(runs):
        t0 = time.perf_counter()
        call()
        ms.append((time.perf_counter() - t0) * 1e3)
    ms.sort()
    return ms[len(ms) // 2], ms[0]


def main():
    path, log2n, runs, c_csv = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    n = 1 << log2n
    c_rows = {}
    for line in open(c_csv):
        f = line.strip().split(",")
        if len(f) == 8 and f[0] == "c" and int(f[2]) == n:
            c_rows[f[1]] = f
    prog = dpp.compile(path, target="cuda")
    x = torch.empty(n, dtype=torch.float32, device="cuda")
    y = torch.empty_like(x)
    prog.inputs(n, 1, out=x)
    prog.inputs(n, 2, out=y)
    x64, y64 = x.double(), y.double()
    refs = {"saxpy": lambda: 1.5 * x64 + y64, "dotp": lambda: (1.5 * x64 * y64).sum(),
            "pipe": lambda: torch.cummax(1.5 * x64 - y64, 0).values}
    print(f"# {torch.cuda.get_device_name()}, torch {torch.__version__}, dpp {dpp.__version__}, n = 2^{log2n}, "
          f"{runs} calls each; times in ms per call (median, fastest)")
    print("entry,path,median_ms,min_ms,vs_c_median,same_bits_as_c,max_rel_err_vs_f64,out_is_given")
    for name in ("saxpy", "dotp", "pipe"):
        entry = prog[name]
        scalar = name == "dotp"
        out = torch.empty_like(x)
        res = {}

        def fresh():
            res["r"] = entry(1.5, x, y)

        def given():
            res["g"] = entry(1.5, x, y, out=None if scalar else out)
        med, fast = timed(fresh, runs)
        gmed, gfast = timed(given, runs)
        r = res["r"]
        checksum = float(r) if scalar else prog.sum64(r)
        ref = refs[name]()
        if scalar:
            err = abs(float(r) - float(ref)) / abs(float(ref))
        else:
            assert isinstance(r, torch.Tensor) and r.device.type == "cuda" and r.dtype == torch.float32
            err = float(((r.double() - ref).abs() / ref.abs().clamp_min(1e-30)).max())
        same_out = scalar or res["g"].data_ptr() == out.data_ptr()
        c = c_rows.get(name)
        c_med = float(c[4]) if c else float("nan")
        same = c is not None and np.float64(c[7]) == np.float64(checksum)
        print(f"{name},python,{med:.4f},{fast:.4f},{med / c_med:.3f},{same},{err:.3g},{'-' if scalar else 'new tensor'}")
        print(f"{name},python out=,{gmed:.4f},{gfast:.4f},{gmed / c_med:.3f},{same},{err:.3g},{same_out}")
        if c:
            print(f"{name},c,{c[4]},{c[5]},1.000,True,,given (kernels {float(c[6]):.4f} ms)")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
