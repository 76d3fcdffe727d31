"""The binding's GPU path without a GPU, through a CUDA driver that does
nothing (bench/host/null_driver.c, named by DPP_LIBCUDA): which arrays a
run is given and what comes back (kinds, shapes, the arrays passed as out),
that nothing is allocated or copied for arrays already on the GPU, and the
error for each misuse.  Kernels do not run there, so no value is checked:
test_cuda.py checks them on a GPU with PyTorch and CuPy.  ctest runs this
file with DPP_NULL_DRIVER_TEST=1 and DPP_LIBCUDA set."""
import ctypes
import os

import numpy as np
import pytest

if not os.environ.get("DPP_NULL_DRIVER_TEST"):
    pytest.skip("needs the null CUDA driver (ctest runs it as python/cuda_null_driver)", allow_module_level=True)

import dpp  # noqa: E402
from dpp._lib import DLTensor  # noqa: E402

SOURCE = """
op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b
op addi(a: i32, b: i32) -> i32 neutral 0 = a + b
entry saxpy(a: f32, x: [n]f32, y: [n]f32) -> [n]f32 = map(|u, v| a * u + v, x, y)
entry sums(x: [n]i32) -> (i32, [n]i32) = (reduce(addi, x), scan(addi, x))
entry scale(v: f32x3, p: [n]f32x3) -> [n]f32x3 = map(|q| q * v, p)
entry total(x: [n]f32) -> f32 = reduce(add, x)
entry positive(x: [n]f32) -> [_]f32 = filter(|v| v > 0.0, x)
entry grid(h: i32, w: i32) -> [h][w]i32 = map(|i, j| i * w + j, iota(h, w))
entry evens(x: [n]i32) -> [_]i32 = filter(|s| s % 2 == 0, iota(reduce(addi, x)))
entry twice(x: [n]f32) -> [_]f32 = filter(|v| v > 0.0, filter(|v| v < 5.0, x))
"""


class Cai:
    """A "GPU" array by __cuda_array_interface__ over host memory (the null
    driver's device memory is host memory too)."""

    def __init__(self, a, strides=None):
        self.host, self.strides = a, strides

    @property
    def __cuda_array_interface__(self):
        return {"shape": self.host.shape, "typestr": self.host.dtype.str, "data": (self.host.ctypes.data, False),
                "strides": self.strides, "version": 3}


class DLManagedTensor(ctypes.Structure):
    _fields_ = [("dl_tensor", DLTensor), ("manager_ctx", ctypes.c_void_p), ("deleter", ctypes.c_void_p)]


_capsule_new = ctypes.pythonapi.PyCapsule_New
_capsule_new.restype, _capsule_new.argtypes = ctypes.py_object, [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_void_p]


class Dlpack:
    """A "GPU" array by DLPack: a capsule describing host memory as CUDA
    device memory of GPU device_id."""

    def __init__(self, a, device_type=2, device_id=0, code=None):
        self.host, self.device = a, (device_type, device_id)
        self.code = code if code is not None else {"f": 2, "i": 0, "u": 1, "b": 6}[a.dtype.kind]
        self.streams = []

    def __dlpack_device__(self):
        return self.device

    def __dlpack__(self, stream=None):
        self.streams.append(stream)
        m = DLManagedTensor()
        t = m.dl_tensor
        t.data, t.device.device_type, t.device.device_id = self.host.ctypes.data, *self.device
        t.ndim, t.dtype.code, t.dtype.bits, t.dtype.lanes = self.host.ndim, self.code, self.host.dtype.itemsize * 8, 1
        self._shape = (ctypes.c_int64 * max(1, self.host.ndim))(*self.host.shape)
        t.shape = ctypes.cast(self._shape, ctypes.POINTER(ctypes.c_int64))
        self._keep = m  # lives with the array (the test's capsules have no deleter)
        return _capsule_new(ctypes.addressof(m), b"dltensor", None)


@pytest.fixture(scope="module")
def prog():
    return dpp.compile(SOURCE, target="cuda", name="null.dpp")


def f32(n):
    return np.arange(n, dtype=np.float32)


def test_results_are_device_arrays_and_nothing_is_copied(prog):
    x, y = Cai(f32(1000)), Dlpack(f32(1000))
    prog.reset_stats()
    r = prog.saxpy(2.0, x, y)
    assert isinstance(r, dpp.DeviceArray) and r.shape == (1000,) and r.dtype == np.float32 and r.ptr
    assert r.__cuda_array_interface__["data"] == (r.ptr, False) and r.__dlpack_device__() == (2, 0)
    assert y.streams == [1]  # asked for the tensor on the legacy default stream
    s = prog.stats()
    assert s["runs"] == 1 and s["bytes_allocated"] == 0, s  # the inputs and the output used in place
    # a DeviceArray is a GPU array for the next run
    assert prog.saxpy(1.0, r, r).shape == (1000,)


def test_out_is_written_in_place(prog):
    out = Cai(np.zeros(64, np.float32))
    assert prog.saxpy(1.0, Cai(f32(64)), Cai(f32(64)), out=out) is out
    grid = Cai(np.zeros((2, 3), np.int32))
    assert prog.grid(2, 3, out=grid) is grid  # no array arguments: the result goes where out says
    outs = (Cai(np.zeros(64, np.int32)),)
    s, c = prog.sums(Cai(np.ones(64, np.int32)), out=outs)
    assert c is outs[0] and isinstance(s, int)


def test_scalars_vectors_tuples_and_computed_lengths(prog):
    assert isinstance(prog.total(Cai(f32(10))), float)
    v = prog.scale((1.0, 2.0, 3.0), Dlpack(np.zeros((5, 3), np.float32)))
    assert v.shape == (5, 3)
    # the null driver's counts are 0: a filter keeps nothing there
    kept = prog.positive(Cai(f32(100)))
    assert isinstance(kept, dpp.DeviceArray) and kept.shape == (0,)
    assert prog.sums(Cai(np.zeros(0, np.int32)))[1].shape == (0,)
    # a filter of a filter is bounded by the input's length; a filter over
    # iota of a reduce's value has no bound before the run to give its array at
    assert prog.twice(Cai(f32(50))).shape == (0,)
    with pytest.raises(dpp.RuntimeError, match="no bound known before the run"):
        prog.evens(Cai(np.ones(4, np.int32)))


def test_misuse_is_a_clear_error(prog):
    x = Cai(f32(8))
    with pytest.raises(TypeError, match="host array and others are GPU"):
        prog.saxpy(1.0, x, f32(8))
    with pytest.raises(TypeError, match="must be an array of float32, not int32"):
        prog.saxpy(1.0, x, Cai(np.zeros(8, np.int32)))
    with pytest.raises(ValueError, match="not C-contiguous"):
        prog.saxpy(1.0, x, Cai(f32(16), strides=(8,)))
    with pytest.raises(ValueError, match="on GPU 3, and the program runs on GPU 0"):
        prog.saxpy(1.0, x, Dlpack(f32(8), device_id=3))
    with pytest.raises(TypeError, match="DLPack device type 4"):
        prog.saxpy(1.0, x, Dlpack(f32(8), device_type=4))
    with pytest.raises(TypeError, match="type code 5"):
        prog.saxpy(1.0, x, Dlpack(f32(8), code=5))
    with pytest.raises(ValueError, match="must have 2 dimensions"):
        prog.scale((1.0, 1.0, 1.0), Cai(f32(9)))
    with pytest.raises(dpp.RuntimeError, match="dimension 1 has 9 elements, but n is 8"):
        prog.saxpy(1.0, x, Cai(f32(9)))
    with pytest.raises(ValueError, match=r"out\[0\] must be float32 of shape \(8,\)"):
        prog.saxpy(1.0, x, x, out=Cai(f32(7)))
    with pytest.raises(ValueError, match="out= gives 2 arrays, and the result has 1"):
        prog.saxpy(1.0, x, x, out=(Cai(f32(8)), Cai(f32(8))))
    with pytest.raises(TypeError, match=r"out\[0\] is not a GPU array"):
        prog.saxpy(1.0, x, x, out=f32(8))
    with pytest.raises(TypeError, match="out= is for GPU arrays"):
        prog.saxpy(1.0, f32(8), f32(8), out=f32(8))
    cpu = dpp.compile(SOURCE, target="cpu")
    with pytest.raises(TypeError, match="compile with target='cuda'"):
        cpu.saxpy(1.0, f32(8), Dlpack(f32(8)))


def test_host_arrays_still_run_on_the_cuda_target(prog):
    r = prog.saxpy(1.0, f32(8), f32(8))
    assert isinstance(r, np.ndarray) and r.shape == (8,)  # zeros: the null driver copies nothing back
    assert prog.grid(2, 3).shape == (2, 3)
