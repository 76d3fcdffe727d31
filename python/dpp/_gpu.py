"""GPU arrays for the CUDA target.

An argument is a GPU array if it says so through DLPack
(``__dlpack_device__`` names a CUDA device, and ``__dlpack__`` gives the
tensor: PyTorch, CuPy, JAX) or through ``__cuda_array_interface__``
(Numba, and again PyTorch and CuPy).  Its device pointer goes to the kernels
as it is: nothing is copied.  Results are made like the first GPU argument
(a ``torch.Tensor`` on its device for PyTorch, a ``cupy.ndarray`` for CuPy)
or, for other producers, as :class:`DeviceArray` over memory dpp allocates.

Streams: ``__dlpack__`` is asked for the tensor on the legacy default
stream (``stream=1``), the one dpp's kernels run on, so the producer orders
its own pending work before them; a run waits for its kernels before it
returns.  ``__cuda_array_interface__`` carries no such promise here: its
producer's work must be complete (or on the default stream) before the call.
"""
import ctypes
from collections import namedtuple

import numpy as np

from ._lib import lib, DLTensor, capsule_pointer, capsule_valid

KDL_CPU, KDL_CUDA, KDL_CUDA_HOST, KDL_CUDA_MANAGED = 1, 2, 3, 13
# (DLPack type code, bits) -> NumPy dtype name; codes 0 int, 1 uint, 2 float, 6 bool
_DL_DTYPES = {(0, 32): "int32", (0, 64): "int64", (1, 8): "uint8", (1, 16): "uint16", (2, 16): "float16",
              (2, 32): "float32", (2, 64): "float64", (6, 8): "bool"}

# ptr: the first element's device address; device: the GPU's number (None
# when the producer does not say); keep: what must live while it is used
GpuArray = namedtuple("GpuArray", "ptr shape dtype device keep")


def _check_compact(shape, strides, what):
    """strides (in elements, or None) are those of a C-contiguous array."""
    if strides is None:
        return
    want = 1
    for extent, stride in zip(reversed(shape), reversed(strides)):
        if extent != 1 and stride != want:
            raise ValueError(f"{what} is not C-contiguous (shape {tuple(shape)}, strides {tuple(strides)} elements); "
                             f"pass a contiguous copy (x.contiguous() in PyTorch, cupy.ascontiguousarray(x))")
        want *= extent


def gpu_array(arg, what):
    """The GPU array arg is, or None if it is a host array (or not an array)."""
    if hasattr(arg, "__dlpack_device__") and hasattr(arg, "__dlpack__"):
        device_type, device_id = arg.__dlpack_device__()
        if device_type == KDL_CPU:
            return None
        if device_type not in (KDL_CUDA, KDL_CUDA_MANAGED):
            raise TypeError(f"{what} is on DLPack device type {device_type}, which dpp cannot read "
                            f"(it reads CUDA GPU memory, type {KDL_CUDA}, and host memory)")
        try:
            capsule = arg.__dlpack__(stream=1)
        except TypeError:  # a producer without the stream keyword
            capsule = arg.__dlpack__()
        return _from_capsule(capsule, arg, what)
    if hasattr(arg, "__cuda_array_interface__"):
        return _from_interface(arg.__cuda_array_interface__, arg, what)
    return None


def _from_capsule(capsule, arg, what):
    if not capsule_valid(capsule, b"dltensor"):
        raise TypeError(f"{what}: its __dlpack__ gave no DLPack tensor (a capsule named 'dltensor')")
    t = DLTensor.from_address(capsule_pointer(capsule, b"dltensor"))  # a DLManagedTensor begins with it
    name = _DL_DTYPES.get((t.dtype.code, t.dtype.bits)) if t.dtype.lanes == 1 else None
    if name is None:
        raise TypeError(f"{what} holds DLPack type code {t.dtype.code}, {t.dtype.bits} bits, {t.dtype.lanes} lanes, "
                        f"which no dpp type is")
    shape = tuple(t.shape[d] for d in range(t.ndim))
    strides = tuple(t.strides[d] for d in range(t.ndim)) if t.strides else None
    _check_compact(shape, strides, what)
    ptr = (t.data or 0) + t.byte_offset
    # the capsule keeps the tensor: the producer's destructor frees it
    # when the capsule goes, as nothing here takes it over
    return GpuArray(ptr, shape, np.dtype(name), t.device.device_id, (capsule, arg))


def _from_interface(cai, arg, what):
    try:
        ptr = int(cai["data"][0] or 0)
        shape = tuple(int(e) for e in cai["shape"])
        dtype = np.dtype(cai["typestr"])
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise TypeError(f"{what}: its __cuda_array_interface__ is not one ({e})") from None
    strides = cai.get("strides")
    if strides is not None:
        if any(s % dtype.itemsize for s in strides):
            raise ValueError(f"{what} has strides {tuple(strides)} bytes, not whole elements")
        strides = tuple(s // dtype.itemsize for s in strides)
    _check_compact(shape, strides, what)
    return GpuArray(ptr, shape, dtype, None, arg)


def device_pointer(obj):
    """The device address of an array made by an allocator() function."""
    if isinstance(obj, DeviceArray):
        return obj.ptr
    root = type(obj).__module__.split(".")[0]
    if root == "torch":
        return obj.data_ptr()
    if root == "cupy":
        return obj.data.ptr
    raise AssertionError(type(obj))


def allocator(program, first):
    """A function (shape, numpy dtype) -> a new GPU array of the kind of the
    argument first (the object given), on the program's GPU."""
    root = type(first).__module__.split(".")[0]
    if root == "torch":
        import torch
        device = first.device
        return lambda shape, dtype: torch.empty(shape, dtype=getattr(torch, dtype.name), device=device)
    if root == "cupy":
        import cupy

        def make(shape, dtype):
            with cupy.cuda.Device(lib.dpp_context_gpu(program._ctx)):
                return cupy.empty(shape, dtype)
        return make
    return lambda shape, dtype: DeviceArray(program, shape, dtype)


def view(obj, shape):
    """obj's first elements as an array of this shape (a computed length's part)."""
    if isinstance(obj, DeviceArray):
        return obj.view(shape)
    return obj.reshape(-1)[:int(np.prod(shape, dtype=np.int64))].reshape(shape)


class DeviceArray:
    """A result in GPU memory that dpp allocated (when no argument came from
    PyTorch or CuPy to make results like it).  Hands the memory to other
    libraries without a copy through ``__cuda_array_interface__``
    (``torch.as_tensor(a, device="cuda")``, ``cupy.asarray(a)``,
    ``numba.cuda.as_cuda_array(a)``); the memory lives while this object or
    a view of it does."""

    def __init__(self, program, shape, dtype, _base=None):
        self.shape, self.dtype = tuple(int(e) for e in shape), np.dtype(dtype)
        self._program, self._base, self._owned = program, _base, False
        self.device = lib.dpp_context_gpu(program._ctx)
        if _base is not None:
            self.ptr = _base.ptr
            return
        ptr = ctypes.c_uint64()
        st = lib.dpp_device_alloc(program._ctx, self.nbytes, ctypes.byref(ptr))
        if st != 0:
            from . import Error, STATUS
            raise Error(lib.dpp_last_error(program._ctx).decode(), STATUS.get(st))
        self.ptr, self._owned = ptr.value, True

    @property
    def size(self):
        return int(np.prod(self.shape, dtype=np.int64))

    @property
    def nbytes(self):
        return self.size * self.dtype.itemsize

    def view(self, shape):
        """The first elements as an array of another shape, over the same memory."""
        out = DeviceArray(self._program, shape, self.dtype, _base=self)
        if out.size > self.size:
            raise ValueError(f"a view of {out.size} elements over {self.size}")
        return out

    @property
    def __cuda_array_interface__(self):
        return {"shape": self.shape, "typestr": self.dtype.str, "data": (self.ptr if self.size else 0, False),
                "strides": None, "version": 3, "stream": None}

    def __dlpack_device__(self):
        return (KDL_CUDA, self.device)

    def __len__(self):
        if not self.shape:
            raise TypeError("len() of a 0-d array")
        return self.shape[0]

    def __repr__(self):
        return f"<dpp.DeviceArray {self.dtype.name}{list(self.shape)} on GPU {self.device} at {self.ptr:#x}>"

    def __del__(self):
        if getattr(self, "_owned", False):
            lib.dpp_device_free(self._program._ctx, self.ptr)
            self._owned = False
