"""Loads libdpp.so and declares the part of dpp.h the binding uses.

The library is looked for in this order: $DPP_LIBRARY (a path), the copy
installed inside this package (pip install), the build tree this package
sits in (build/runtime, for use without installing), then the system's
search path (an installed dpp: ldconfig, LD_LIBRARY_PATH)."""
import ctypes
import ctypes.util
import glob
import os

_here = os.path.dirname(os.path.abspath(__file__))


def _candidates():
    if os.environ.get("DPP_LIBRARY"):
        yield os.environ["DPP_LIBRARY"]
    yield from sorted(glob.glob(os.path.join(_here, "libdpp.so*")))
    root = os.path.dirname(os.path.dirname(_here))
    for build in ("build", "build-python"):
        yield os.path.join(root, build, "runtime", "libdpp.so")
    found = ctypes.util.find_library("dpp")
    if found:
        yield found


def _load():
    tried = []
    for path in _candidates():
        if os.path.sep in path and not os.path.exists(path):
            tried.append(path)
            continue
        try:
            return ctypes.CDLL(path)
        except OSError as e:
            tried.append(f"{path} ({e})")
    raise ImportError("dpp: libdpp.so not found; build dpp (cmake --build build), install it "
                      "(cmake --install), or set DPP_LIBRARY; tried: " + "; ".join(tried))


lib = _load()

c_int, c_int64, c_double, c_void_p, c_char_p, c_size_t = (ctypes.c_int, ctypes.c_int64, ctypes.c_double,
                                                          ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t)

# dpp_dtype order: (NumPy name, kind)
DTYPES = [("bool", "b"), ("uint8", "u"), ("uint16", "u"), ("float16", "f"), ("int32", "i"), ("int64", "i"),
          ("float32", "f"), ("float64", "f")]
DTYPE_OF = {"bool": 0, "u8": 1, "u16": 2, "f16": 3, "i32": 4, "i64": 5, "f32": 6, "f64": 7}
STATUS = {1: "program", 2: "argument", 3: "unsupported", 4: "target", 5: "run", 6: "memory"}


class Npy(ctypes.Structure):
    _fields_ = [("dtype", c_int), ("ndim", c_int), ("shape", c_int64 * 8), ("count", c_int64), ("data", c_void_p)]


class Value(ctypes.Structure):
    pass


Value._fields_ = [("kind", c_int), ("dtype", c_int), ("width", c_int), ("i", c_int64 * 4), ("f", c_double * 4),
                  ("array", Npy), ("count", c_int), ("items", ctypes.POINTER(Value))]


class Options(ctypes.Structure):
    _fields_ = [("no_fuse", c_int), ("debug", c_int), ("float64", c_int), ("threads", c_int),
                ("step_budget", c_int64), ("texture", c_int), ("count_samples", c_int), ("pairwise", c_int),
                ("cache_dir", c_char_p), ("cuda_items", c_int), ("cuda_threads", c_int),
                ("cuda_backoff_ns", c_int), ("check_ops", c_int), ("no_packets", c_int)]


class Stats(ctypes.Structure):
    _fields_ = [("runs", c_int64), ("front_end_runs", c_int64), ("interp_steps", c_int64),
                ("kernels_launched", c_int64), ("bytes_allocated", c_int64), ("peak_bytes", c_int64),
                ("early_exit_evaluated", c_int64), ("samples_evaluated", c_int64), ("segments_split", c_int64),
                ("compile_ms", c_double), ("clang_ms", c_double), ("optimise_ms", c_double), ("run_ms", c_double),
                ("kernel_ms", c_double), ("clang_runs", c_int), ("optimiser_runs", c_int), ("nvrtc_ms", c_double),
                ("nvrtc_runs", c_int), ("cache_hits", c_int), ("cache_misses", c_int), ("cache_rebuilt", c_int),
                ("cache_refused", c_int), ("device_drop_bytes", c_int64), ("device_launches", c_int64),
                ("device_memsets", c_int64)]


def _declare(name, restype, *argtypes):
    f = getattr(lib, name)
    f.restype, f.argtypes = restype, list(argtypes)


_declare("dpp_version", c_char_p)
_declare("dpp_options_default", None, ctypes.POINTER(Options))
_declare("dpp_context_create", c_int, c_int, ctypes.POINTER(Options), ctypes.POINTER(c_void_p), c_char_p, c_size_t)
_declare("dpp_context_destroy", None, c_void_p)
_declare("dpp_last_error", c_char_p, c_void_p)
_declare("dpp_compile_typed", c_int, c_void_p, c_char_p, c_char_p, c_size_t, ctypes.POINTER(c_char_p), c_int,
         ctypes.POINTER(c_void_p))
_declare("dpp_program_free", None, c_void_p)
_declare("dpp_program_warnings", c_char_p, c_void_p)
_declare("dpp_entry_signature", c_int, c_void_p, c_char_p, c_char_p, c_size_t)
_declare("dpp_round_to", c_double, c_int, c_double)
_declare("dpp_array", Value, ctypes.POINTER(Npy))
_declare("dpp_value_free", None, ctypes.POINTER(Value))
_declare("dpp_run", c_int, c_void_p, c_char_p, ctypes.POINTER(Value), c_int, ctypes.POINTER(Value))
_declare("dpp_run_device", c_int, c_void_p, c_char_p, ctypes.POINTER(Value), c_int, ctypes.POINTER(Value), c_int,
         ctypes.POINTER(Value))
_declare("dpp_result_arrays", c_int, c_void_p, c_char_p, ctypes.POINTER(Value), c_int, ctypes.POINTER(Value), c_int)
_declare("dpp_device_alloc", c_int, c_void_p, c_size_t, ctypes.POINTER(ctypes.c_uint64))
_declare("dpp_device_free", c_int, c_void_p, ctypes.c_uint64)
_declare("dpp_context_gpu", c_int, c_void_p)
_declare("dpp_cuda_device_count", c_int)
_declare("dpp_get_stats", None, c_void_p, ctypes.POINTER(Stats))
_declare("dpp_reset_stats", None, c_void_p)


# DLPack (dlpack.h, version 0.8: the capsule named "dltensor")
class DLDevice(ctypes.Structure):
    _fields_ = [("device_type", ctypes.c_int32), ("device_id", ctypes.c_int32)]


class DLDataType(ctypes.Structure):
    _fields_ = [("code", ctypes.c_uint8), ("bits", ctypes.c_uint8), ("lanes", ctypes.c_uint16)]


class DLTensor(ctypes.Structure):
    _fields_ = [("data", c_void_p), ("device", DLDevice), ("ndim", ctypes.c_int32), ("dtype", DLDataType),
                ("shape", ctypes.POINTER(c_int64)), ("strides", ctypes.POINTER(c_int64)),
                ("byte_offset", ctypes.c_uint64)]


capsule_pointer = ctypes.pythonapi.PyCapsule_GetPointer
capsule_pointer.restype, capsule_pointer.argtypes = c_void_p, [ctypes.py_object, c_char_p]
capsule_valid = ctypes.pythonapi.PyCapsule_IsValid
capsule_valid.restype, capsule_valid.argtypes = c_int, [ctypes.py_object, c_char_p]
