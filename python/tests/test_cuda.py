"""The binding on a GPU: PyTorch tensors, CuPy arrays and JAX arrays in and
out without copies (checked by pointer), results against PyTorch's own,
computed lengths, streams, and misuse.  Skipped where there is no GPU or
no PyTorch; bench/gpu/python.sh runs it on a GPU machine (as a script
where pytest is missing: python3 python/tests/test_cuda.py)."""
import numpy as np
import pytest

import dpp

torch = pytest.importorskip("torch")
if not torch.cuda.is_available():
    pytest.skip("no GPU", allow_module_level=True)

SOURCE = """
op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b
op addi(a: i32, b: i32) -> i32 neutral 0 = a + b
entry saxpy(a: f32, x: [n]f32, y: [n]f32) -> [n]f32 = map(|u, v| a * u + v, x, y)
entry sums(x: [n]i32) -> (i32, [n]i32) = (reduce(addi, x), scan(addi, x))
entry scale(v: f32x3, p: [n]f32x3) -> [n]f32x3 = map(|q| q * v, p)
entry positive(x: [n]f32) -> [_]f32 = filter(|v| v > 0.0, x)
entry grid(h: i32, w: i32) -> [h][w]i32 = map(|i, j| i * w + j, iota(h, w))
"""


@pytest.fixture(scope="module")
def prog():
    return dpp.compile(SOURCE, target="cuda", name="gpu.dpp")


def test_torch_in_and_out(prog):
    x = torch.arange(1 << 20, dtype=torch.float32, device="cuda")
    y = torch.full_like(x, 0.25)
    r = prog.saxpy(1.5, x, y)
    assert isinstance(r, torch.Tensor) and r.device == x.device and r.dtype == torch.float32
    assert torch.equal(r, 1.5 * x + y)
    out = torch.empty_like(x)
    assert prog.saxpy(2.0, x, y, out=out) is out and torch.equal(out, 2.0 * x + y)
    prog.reset_stats()
    prog.saxpy(2.0, x, y, out=out)
    assert prog.stats()["bytes_allocated"] == 0  # inputs and output in place: no device copy
    i = torch.randint(-100, 100, (100001,), dtype=torch.int32, device="cuda")
    s, c = prog.sums(i)
    assert s == int(i.sum()) and torch.equal(c, torch.cumsum(i, 0, dtype=torch.int32))
    p = torch.rand(1000, 3, device="cuda")
    assert torch.equal(prog.scale((1.0, 2.0, -1.0), p), p * torch.tensor([1.0, 2.0, -1.0], device="cuda"))
    g = torch.empty(3, 4, dtype=torch.int32, device="cuda")
    assert prog.grid(3, 4, out=g) is g and g.flatten().tolist() == list(range(12))


def test_computed_length_is_a_view(prog):
    x = torch.randn(1 << 18, device="cuda")
    kept = prog.positive(x)
    assert isinstance(kept, torch.Tensor) and torch.equal(kept, x[x > 0])


def test_work_on_another_stream_is_ordered(prog):
    s = torch.cuda.Stream()
    with torch.cuda.stream(s):
        x = torch.ones(1 << 24, device="cuda")
        x.mul_(3.0)  # pending on s when dpp reads x
        r = prog.saxpy(1.0, x, x)
    torch.cuda.synchronize()
    assert float(r.min()) == 6.0 and float(r.max()) == 6.0


def test_misuse(prog):
    x = torch.zeros(16, device="cuda")
    with pytest.raises(ValueError, match="not C-contiguous"):
        prog.saxpy(1.0, x[::2], x[::2])
    with pytest.raises(TypeError, match="must be an array of float32, not float64"):
        prog.saxpy(1.0, x, x.double())
    with pytest.raises(TypeError, match="host array and others are GPU"):
        prog.saxpy(1.0, x, np.zeros(16, np.float32))
    with pytest.raises(ValueError, match=r"out\[0\] must be float32"):
        prog.saxpy(1.0, x, x, out=torch.empty(15, device="cuda"))
    cpu = dpp.compile(SOURCE, target="cpu")
    with pytest.raises(TypeError, match="compile with target='cuda'"):
        cpu.saxpy(1.0, x, x)


def test_cupy(prog):
    cupy = pytest.importorskip("cupy")
    x = cupy.arange(4096, dtype=cupy.float32)
    r = prog.saxpy(0.5, x, x)
    assert isinstance(r, cupy.ndarray) and bool((r == 1.5 * x).all())
    out = cupy.empty_like(x)
    assert prog.saxpy(0.5, x, x, out=out) is out
    assert out.data.ptr == prog.saxpy(0.5, x, x, out=out).data.ptr


def test_jax_and_device_arrays(prog):
    jnp = pytest.importorskip("jax.numpy")
    import jax
    try:
        gpu = jax.devices("gpu")[0]
    except RuntimeError:
        pytest.skip("JAX has no GPU here")
    x = jax.device_put(jnp.arange(1000, dtype=jnp.float32), gpu)
    r = prog.saxpy(2.0, x, x)  # from DLPack; the result in dpp's own memory
    assert isinstance(r, dpp.DeviceArray)
    t = torch.as_tensor(r, device="cuda")  # through __cuda_array_interface__, no copy
    assert t.data_ptr() == r.ptr and torch.equal(t.cpu(), torch.arange(1000, dtype=torch.float32) * 3)


if __name__ == "__main__":
    import inspect
    p = dpp.compile(SOURCE, target="cuda", name="gpu.dpp")
    failed = 0
    for name, fn in list(globals().items()):
        if name.startswith("test_") and inspect.isfunction(fn):
            try:
                fn(p)
                print(f"ok {name}")
            except pytest.skip.Exception as e:
                print(f"skipped {name}: {e}")
            except Exception as e:  # noqa: BLE001 (a report of each test)
                failed += 1
                print(f"FAILED {name}: {type(e).__name__}: {e}")
    print(f"{'FAILED' if failed else 'passed'}: {failed} failed")
    raise SystemExit(1 if failed else 0)
