"""dpp from Python: compile data-parallel pipelines and run their entry
points on NumPy arrays (and on any CPU array with ``__dlpack__``).

    import numpy as np, dpp
    prog = dpp.compile("entry saxpy(a: f32, x: [n]f32, y: [n]f32) -> [n]f32 ="
                       " map(|u, v| a * u + v, x, y)", target="cpu")
    prog.saxpy(2.0, np.ones(4, np.float32), np.arange(4, dtype=np.float32))

A binding over ``libdpp.so`` through ctypes: arrays are passed to the
library without a copy, results come back as NumPy arrays over the
library's own memory (freed with the array), and the GIL is released while
a program compiles or runs.  Compile errors raise :class:`CompileError`
(its ``diagnostics`` are the ``file:line:col: error: ...`` lines), errors
while running :class:`RuntimeError`.
"""
import ctypes
import os
import re

import numpy as np

from ._lib import lib, Npy, Value, Options, Stats, STATUS, DTYPES, DTYPE_OF
from . import _gpu
from ._gpu import DeviceArray

__version__ = lib.dpp_version().decode()
__all__ = ["compile", "render", "transfer_function", "CompileError", "RuntimeError", "Program", "Error",
           "DeviceArray", "__version__"]

_builtin_runtime_error = RuntimeError


class Error(Exception):
    """Any error dpp reports; ``status`` names the kind (dpp_status)."""

    def __init__(self, message, status=None):
        super().__init__(message)
        self.status = status


class CompileError(Error):
    """The program has errors; ``diagnostics`` holds each located message."""

    def __init__(self, message, status=None):
        super().__init__(message, status)
        self.diagnostics = [line for line in message.splitlines() if re.match(r"^\S+:\d+:\d+: (error|warning)", line)]


class RuntimeError(Error, _builtin_runtime_error):  # noqa: A001 (dpp.RuntimeError is also a RuntimeError)
    """A run failed: an argument of the wrong type or shape, an index out
    of range with debug=True, memory, or the target."""


_TARGETS = {"interp": 0, "cpu": 1, "cuda": 2}
_CHECK_OPS = {"warn": 0, "error": 1, "off": 2}


def _parse_type(text):
    """'[n][m]f32x3' -> ('array', 2, 'f32x3'); 'f32' -> ('scalar', 'f32');
    '(i32, [n]f32)' -> ('tuple', [...])."""
    text = text.strip()
    if text.startswith("("):
        inner, depth, parts, start = text[1:-1], 0, [], 0
        for i, ch in enumerate(inner):
            depth += ch in "([" and 1 or ch in ")]" and -1 or 0
            if ch == "," and depth == 0:
                parts.append(inner[start:i])
                start = i + 1
        parts.append(inner[start:])
        return ("tuple", [_parse_type(p) for p in parts if p.strip()])
    rank = 0
    while text.startswith("["):
        text = text[text.index("]") + 1:]
        rank += 1
    return ("array", rank, text) if rank else ("scalar", text)


def _scalar_dtype(name):
    """'f32x3' -> (float32 dtype index, 3)."""
    m = re.fullmatch(r"(bool|u8|u16|i32|i64|f16|f32|f64)(?:x([234]))?", name)
    if not m:
        return None, 0
    return DTYPE_OF[m.group(1)], int(m.group(2) or 1)


class Program:
    """A compiled program; its entry points are attributes (or items)."""

    def __init__(self, ctx, prog, target, keep):
        self._ctx, self._prog, self.target, self._keep = ctx, prog, target, keep
        self._entries = {}

    def __del__(self):
        if getattr(self, "_prog", None):
            lib.dpp_program_free(self._prog)
            self._prog = None
        if getattr(self, "_ctx", None):
            lib.dpp_context_destroy(self._ctx)
            self._ctx = None

    @property
    def warnings(self):
        """What compiling warned about (operators failing the sampled checks)."""
        return lib.dpp_program_warnings(self._prog).decode()

    def stats(self):
        """Totals of this program's context: kernels launched, times, peak bytes."""
        s = Stats()
        lib.dpp_get_stats(self._ctx, ctypes.byref(s))
        return {name: getattr(s, name) for name, _ in Stats._fields_}

    def reset_stats(self):
        lib.dpp_reset_stats(self._ctx)

    def __getitem__(self, name):
        if name not in self._entries:
            n = lib.dpp_entry_signature(self._prog, name.encode(), None, 0)
            if n < 0:
                raise KeyError(f"the program has no entry point '{name}'")
            buf = ctypes.create_string_buffer(n + 1)
            lib.dpp_entry_signature(self._prog, name.encode(), buf, n + 1)
            lines = buf.value.decode().splitlines()
            params = [tuple(p.split(": ", 1)) for p in lines[:-1]]
            self._entries[name] = Entry(self, name, params, lines[-1][3:])
        return self._entries[name]

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self[name]
        except KeyError as e:
            raise AttributeError(str(e)) from None


class Entry:
    """An entry point: call it with its arguments in order."""

    def __init__(self, program, name, params, result):
        self.program, self.name, self.params, self.result = program, name, params, result
        self.__doc__ = f"{name}({', '.join(f'{p}: {t}' for p, t in params)}) -> {result}"

    def __repr__(self):
        return f"<dpp entry {self.__doc__}>"

    def __call__(self, *args, out=None):
        """Runs the entry.  On the CUDA target, GPU arrays (PyTorch and CuPy
        tensors, anything with __dlpack__ or __cuda_array_interface__) are
        used in place and the result's arrays are GPU arrays of the first
        one's kind, or the arrays given as out (one, or a tuple in the
        result's order), written in place."""
        if len(args) != len(self.params):
            raise TypeError(f"{self.name} takes {len(self.params)} arguments ({', '.join(p for p, _ in self.params)}), "
                            f"not {len(args)}")
        keep = []
        gpus = [] if self.program.target == "cuda" else None
        values = (Value * max(1, len(args)))()
        for i, (arg, (pname, ptype)) in enumerate(zip(args, self.params)):
            values[i] = _to_value(arg, _parse_type(ptype), f"argument {i + 1} ('{pname}')", keep, gpus)
        # on the GPU if an array argument is there, or if there are none and
        # the results go to the arrays given
        on_gpu = gpus is not None and (any(g[0] for g in gpus) or (not gpus and out is not None))
        if on_gpu and not all(g[0] for g in gpus):
            host = next(what for g_on, what, _, _ in gpus if not g_on)
            raise TypeError(f"{self.name}: {host} is a host array and others are GPU arrays; pass all of them on "
                            f"the GPU (or all on the host)")
        if on_gpu:
            for _, what, _, g in gpus:
                _check_device(self.program, g, what)
            return self._run_device(values, len(args), gpus, keep, out)
        if out is not None:
            raise TypeError(f"{self.name}: out= is for GPU arrays on the CUDA target")
        result = Value()
        prog = self.program
        st = lib.dpp_run(prog._prog, self.name.encode(), values, len(args), ctypes.byref(result))
        if st != 0:
            raise RuntimeError(lib.dpp_last_error(prog._ctx).decode(), STATUS.get(st))
        owner = _Owner(result)
        return _from_value(owner.value, owner)

    def _run_device(self, values, nargs, gpus, keep, out):
        prog, name = self.program, self.name.encode()
        room = 16
        layout = (Value * room)()
        n = lib.dpp_result_arrays(prog._prog, name, values, nargs, layout, room)
        if n > room:
            layout = (Value * n)()
            n = lib.dpp_result_arrays(prog._prog, name, values, nargs, layout, n)
        if n < 0:
            raise RuntimeError(lib.dpp_last_error(prog._ctx).decode(), STATUS.get(2))
        shapes = [tuple(layout[k].array.shape[d] for d in range(layout[k].array.ndim)) for k in range(n)]
        dtypes = [np.dtype(DTYPES[layout[k].array.dtype][0]) for k in range(n)]
        if out is not None:
            arrays = list(out) if isinstance(out, (tuple, list)) else [out]
            if len(arrays) != n:
                raise ValueError(f"{self.name}: out= gives {len(arrays)} arrays, and the result has {n}")
            for k, a in enumerate(arrays):
                g = _gpu.gpu_array(a, f"out[{k}]")
                if g is None:
                    raise TypeError(f"out[{k}] is not a GPU array")
                if g.dtype != dtypes[k] or g.shape != shapes[k]:
                    raise ValueError(f"out[{k}] must be {dtypes[k].name} of shape {shapes[k]}, not {g.dtype.name} "
                                     f"of shape {g.shape}")
                _check_device(prog, g, f"out[{k}]")
                keep.append(g)
                layout[k].array.data = g.ptr or None
        else:
            make = _gpu.allocator(prog, gpus[0][2])
            arrays = [make(shapes[k], dtypes[k]) for k in range(n)]
            for k, a in enumerate(arrays):
                layout[k].array.data = _gpu.device_pointer(a) or None
        for k in range(n):  # an empty output still needs an address
            if not layout[k].array.data:
                layout[k].array.data = 1
        result = Value()
        st = lib.dpp_run_device(prog._prog, name, values, nargs, layout, n, ctypes.byref(result))
        if st != 0:
            raise RuntimeError(lib.dpp_last_error(prog._ctx).decode(), STATUS.get(st))
        owner = _Owner(result)
        return _from_device_value(owner.value, iter(zip(arrays, shapes)), owner)


class _Owner:
    """Holds a result's memory until the last array over it goes."""

    def __init__(self, value):
        self.value = value

    def __del__(self):
        lib.dpp_value_free(ctypes.byref(self.value))


def _check_device(prog, g, what):
    gpu = lib.dpp_context_gpu(prog._ctx)
    if g.device is not None and g.device != gpu:
        raise ValueError(f"{what} is on GPU {g.device}, and the program runs on GPU {gpu} (DPP_CUDA_DEVICE)")


def _from_device_value(v, arrays, owner):
    """The result of a device run: its arrays are the given ones, in order
    (cut to the run's length where the program computed it)."""
    if v.kind == 2:
        return tuple(_from_device_value(v.items[j], arrays, owner) for j in range(v.count))
    if v.kind == 0:
        return _from_value(v, owner)
    obj, shape = next(arrays)
    got = tuple(v.array.shape[d] for d in range(v.array.ndim)) + shape[v.array.ndim:]
    return obj if got == shape else _gpu.view(obj, got)


def _to_value(arg, kind, what, keep, gpus=None):
    if kind[0] == "tuple":
        if not isinstance(arg, (tuple, list)) or len(arg) != len(kind[1]):
            raise TypeError(f"{what} must be a tuple of {len(kind[1])} values")
        items = (Value * len(kind[1]))()
        for j, (a, k) in enumerate(zip(arg, kind[1])):
            items[j] = _to_value(a, k, f"{what}.{j}", keep, gpus)
        keep.append(items)
        v = Value()
        v.kind, v.count, v.items = 2, len(kind[1]), ctypes.cast(items, ctypes.POINTER(Value))
        return v
    if kind[0] == "scalar":
        dtype, width = _scalar_dtype(kind[1])
        if dtype is None:
            raise TypeError(f"{what}: values of type {kind[1]} cannot be passed from Python (pass tuples for records)")
        parts = list(arg) if width > 1 else [arg]
        if len(parts) != width:
            raise TypeError(f"{what} must be {width} numbers ({kind[1]})")
        v = Value()
        v.kind, v.dtype, v.width = 0, dtype, width
        for c, x in enumerate(parts):
            if isinstance(x, np.ndarray) and x.ndim == 0:
                x = x.item()
            if DTYPES[dtype][1] in "fc":
                v.f[c] = lib.dpp_round_to(dtype, float(x))
            else:
                if isinstance(x, float) or not isinstance(x, (int, np.integer, bool, np.bool_)):
                    raise TypeError(f"{what} must be an integer ({kind[1]}), not {type(x).__name__}")
                v.i[c] = int(x)
        return v
    _, rank, elem = kind
    dtype, width = _scalar_dtype(elem)
    if dtype is None:
        raise TypeError(f"{what}: arrays of {elem} cannot be passed from Python")
    want = np.dtype(DTYPES[dtype][0])
    if gpus is not None:
        g = _gpu.gpu_array(arg, what)
        gpus.append((g is not None, what, arg, g))
        if g is not None:
            _check_array(g.dtype, g.shape, rank, width, want, what)
            keep.append(g)
            return _array_value(dtype, g.shape, g.ptr)
    a = _as_host_array(arg, what)
    _check_array(a.dtype, a.shape, rank, width, want, what)
    if not a.flags.c_contiguous:
        raise ValueError(f"{what} is not C-contiguous (strides {a.strides}); pass numpy.ascontiguousarray(x)")
    keep.append(a)
    return _array_value(dtype, a.shape, a.ctypes.data)


def _check_array(got, shape, rank, width, want, what):
    """An array of dtype got and this shape is one of rank dimensions of
    elements of dtype want and width (a vector's, 1 for a scalar)."""
    if got != want:
        raise TypeError(f"{what} must be an array of {want.name}, not {got.name}")
    ndim = rank + (width > 1)
    if len(shape) != ndim or (width > 1 and shape[-1] != width):
        text = "".join("[n]" for _ in range(rank)) + (f" x {width}" if width > 1 else "")
        raise ValueError(f"{what} must have {ndim} dimensions ({text}), not shape {tuple(shape)}")


def _array_value(dtype, shape, ptr):
    """The dpp_value of an array of dpp dtype and shape whose data is at ptr."""
    n = Npy()
    n.dtype, n.ndim, n.count = dtype, len(shape), int(np.prod(shape, dtype=np.int64))
    for d, e in enumerate(shape):
        n.shape[d] = e
    n.data = ptr if n.count else None
    return lib.dpp_array(ctypes.byref(n))


def _as_host_array(arg, what):
    if isinstance(arg, np.ndarray):
        return arg
    if hasattr(arg, "__dlpack_device__"):
        device, _ = arg.__dlpack_device__()
        if device != 1:  # kDLCPU
            raise TypeError(f"{what} is on a device (DLPack device type {device}); a program compiled for "
                            f"the CPU takes host arrays: move it to the CPU, or compile with target='cuda'")
        return np.from_dlpack(arg)  # no copy
    return np.asarray(arg)


def _from_value(v, owner):
    if v.kind == 2:
        return tuple(_from_value(v.items[j], owner) for j in range(v.count))
    if v.kind == 0:
        name, kind = DTYPES[v.dtype]
        parts = [v.f[c] if kind in "fc" else (bool(v.i[c]) if kind == "b" else v.i[c]) for c in range(v.width)]
        return parts[0] if v.width == 1 else tuple(parts)
    a = v.array
    shape = tuple(a.shape[d] for d in range(a.ndim))
    dtype = np.dtype(DTYPES[a.dtype][0])
    if not a.count or not a.data:
        return np.zeros(shape, dtype)
    buf = (ctypes.c_char * (a.count * dtype.itemsize)).from_address(a.data)
    buf._owner = owner  # the memory lives as long as any array over it
    return np.frombuffer(buf, dtype).reshape(shape)


def compile(program, target="cpu", *, name=None, types=None, no_fuse=False, debug=False, float64=False,  # noqa: A001
            threads=0, pairwise=False, check_ops="warn", cache_dir=None, step_budget=0):
    """Compiles a program: its text, or the path of a .dpp file.

    target: "cpu", "cuda" or "interp".  types: {"Voxel": "u8"} binds the
    program's type aliases.  The other options are dpp_options' (see dpp.h).
    Raises CompileError with the located diagnostics."""
    if target not in _TARGETS:
        raise ValueError(f"target must be one of {', '.join(_TARGETS)}, not {target!r}")
    if check_ops not in _CHECK_OPS:
        raise ValueError(f"check_ops must be one of {', '.join(_CHECK_OPS)}, not {check_ops!r}")
    is_path = isinstance(program, os.PathLike) or (isinstance(program, str) and "\n" not in program and
                                                   program.endswith(".dpp"))
    if is_path:
        path = os.fspath(program)
        with open(path, "rb") as f:
            text = f.read()
    else:
        path, text = name or "<python>", program.encode() if isinstance(program, str) else bytes(program)
    o = Options()
    lib.dpp_options_default(ctypes.byref(o))
    o.no_fuse, o.debug, o.float64, o.threads, o.pairwise = int(no_fuse), int(debug), int(float64), threads, int(pairwise)
    o.step_budget, o.check_ops = step_budget, _CHECK_OPS[check_ops]
    keep = [cache_dir.encode()] if cache_dir is not None else []
    if cache_dir is not None:
        o.cache_dir = keep[0]
    ctx = ctypes.c_void_p()
    err = ctypes.create_string_buffer(2048)
    st = lib.dpp_context_create(_TARGETS[target], ctypes.byref(o), ctypes.byref(ctx), err, len(err))
    if st != 0:
        raise Error(err.value.decode(), STATUS.get(st))
    prog = ctypes.c_void_p()
    bindings = list((types or {}).items())
    arr = (ctypes.c_char_p * max(1, 2 * len(bindings)))(*[s.encode() for kv in bindings for s in kv])
    st = lib.dpp_compile_typed(ctx, path.encode(), text, len(text), arr, len(bindings), ctypes.byref(prog))
    if st != 0:
        message = lib.dpp_last_error(ctx).decode()
        lib.dpp_context_destroy(ctx)
        raise (CompileError if st == 1 else Error)(message, STATUS.get(st))
    return Program(ctx, prog, target, keep)


from .render import render, transfer_function  # noqa: E402 (it uses compile)
