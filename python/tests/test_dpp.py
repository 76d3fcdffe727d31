"""The Python binding on the CPU target and the interpreter: NumPy arrays in
and out without copies, DLPack, scalars, vectors and tuples, every dtype,
errors with their diagnostics, threads, and results that outlive their
program."""
import threading

import numpy as np
import pytest

import dpp

SOURCE = """
op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b
op addi(a: i32, b: i32) -> i32 neutral 0 = a + b
entry saxpy(a: f32, x: [n]f32, y: [n]f32) -> [n]f32 = map(|u, v| a * u + v, x, y)
entry total(x: [n]f32) -> f32 = reduce(add, x)
entry sums(x: [n]i32) -> (i32, [n]i32) = (reduce(addi, x), scan(addi, x))
entry scale(v: f32x3, p: [n]f32x3) -> [n]f32x3 = map(|q| q * v, p)
entry grid(h: i32, w: i32) -> [h][w]i32 = map(|i, j| i * w + j, iota(h, w))
entry pick(x: [n]f32, i: i32) -> f32 = x[i]
entry flag(b: bool, x: i64) -> i64 = if b then x else -x
"""
TARGETS = ["cpu", "interp"]


@pytest.fixture(scope="module", params=TARGETS)
def prog(request):
    return dpp.compile(SOURCE, target=request.param, name="test.dpp")


def test_version():
    assert dpp.__version__.count(".") == 2


def test_saxpy(prog):
    x = np.arange(1000, dtype=np.float32)
    y = np.full(1000, 0.5, np.float32)
    got = prog.saxpy(1.5, x, y)
    assert got.dtype == np.float32 and got.shape == (1000,)
    np.testing.assert_array_equal(got, np.float32(1.5) * x + y)


def test_scalars_tuples_vectors(prog):
    x = np.array([3, 1, 4, 1, 5], np.int32)
    s, c = prog.sums(x)
    assert s == 14 and c.tolist() == [3, 4, 8, 9, 14]
    p = np.arange(12, dtype=np.float32).reshape(4, 3)
    np.testing.assert_array_equal(prog.scale((1.0, 2.0, -1.0), p), p * np.float32([1, 2, -1]))
    assert prog.grid(2, 3).tolist() == [[0, 1, 2], [3, 4, 5]]
    assert prog.flag(True, 2 ** 40) == 2 ** 40 and prog.flag(False, 7) == -7
    assert prog.total(np.zeros(0, np.float32)) == 0.0


def test_dlpack_without_copy(prog):
    class Foreign:  # an array known only through DLPack (NumPy's own __dlpack__)
        def __init__(self, a):
            self.a = a

        def __dlpack__(self, **kwargs):
            return self.a.__dlpack__(**kwargs)

        def __dlpack_device__(self):
            return self.a.__dlpack_device__()

    x = np.arange(10, dtype=np.float32)
    assert prog.total(Foreign(x)) == 45.0
    assert np.from_dlpack(Foreign(x)).ctypes.data == x.ctypes.data  # the same memory, no copy


def test_result_outlives_program():
    p = dpp.compile(SOURCE, target="cpu")
    r = p.saxpy(2.0, np.ones(5, np.float32), np.ones(5, np.float32))
    del p
    import gc
    gc.collect()
    assert r.tolist() == [3.0] * 5


def test_wrong_arguments(prog):
    with pytest.raises(TypeError, match="argument 2 \\('x'\\) must be an array of float32, not float64"):
        prog.saxpy(1.0, np.ones(3), np.ones(3, np.float32))
    with pytest.raises(ValueError, match="not C-contiguous"):
        prog.saxpy(1.0, np.ones(6, np.float32)[::2], np.ones(3, np.float32))
    with pytest.raises(ValueError, match="must have 1 dimensions"):
        prog.saxpy(1.0, np.ones((3, 1), np.float32), np.ones(3, np.float32))
    with pytest.raises(TypeError, match="takes 3 arguments"):
        prog.saxpy(1.0)
    with pytest.raises(TypeError, match="must be an integer"):
        prog.grid(2.5, 3)
    with pytest.raises(dpp.RuntimeError, match="but n is 3") as e:
        prog.saxpy(1.0, np.ones(3, np.float32), np.ones(4, np.float32))
    assert isinstance(e.value, RuntimeError) and e.value.status == "argument"
    with pytest.raises(AttributeError, match="no entry point 'nope'"):
        prog.nope


def test_debug_index_error():
    p = dpp.compile(SOURCE, target="cpu", debug=True, name="test.dpp")
    with pytest.raises(dpp.RuntimeError, match="test.dpp:9:42: runtime error: index 7 is out of range"):
        p.pick(np.ones(3, np.float32), 7)
    assert dpp.compile(SOURCE, target="cpu").pick(np.arange(3, dtype=np.float32), 7) == 2.0  # clamped


def test_compile_errors():
    with pytest.raises(dpp.CompileError) as e:
        dpp.compile("entry f(x: i32) -> f32 = x + 1.0", name="bad.dpp")
    assert e.value.diagnostics and e.value.diagnostics[0].startswith("bad.dpp:1:")
    with pytest.raises(ValueError, match="target must be"):
        dpp.compile(SOURCE, target="tpu")
    with pytest.raises(FileNotFoundError):
        dpp.compile("/nonexistent/x.dpp")


def test_every_dtype():
    for t, d in [("u8", np.uint8), ("u16", np.uint16), ("i32", np.int32), ("i64", np.int64), ("f16", np.float16),
                 ("f32", np.float32), ("f64", np.float64), ("bool", np.bool_)]:
        p = dpp.compile(f"entry id(x: [n]{t}) -> [n]{t} = x", target="cpu")
        x = (np.arange(7) % 2).astype(d)
        got = p.id(x)
        assert got.dtype == d and got.tobytes() == x.tobytes(), t


def test_threads():
    """Programs of their own in several threads at once, each result right."""
    errors = []

    def work(k):
        try:
            p = dpp.compile(SOURCE, target="cpu", threads=1)
            x = np.full(100000, k, np.float32)
            for _ in range(5):
                r = p.saxpy(2.0, x, x)
                if not (r == 3 * k).all():
                    errors.append(k)
        except Exception as e:  # pragma: no cover
            errors.append(repr(e))

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors


def test_stats_and_types():
    p = dpp.compile("type T = f32\nentry id(x: [n]T) -> [n]T = x", target="cpu", types={"T": "u8"})
    x = np.arange(5, dtype=np.uint8)
    assert p.id(x).dtype == np.uint8
    assert p.stats()["kernels_launched"] >= 1
