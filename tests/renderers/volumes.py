"""Volume files for the renderers' tests."""
import gzip
import struct


def nifti(path, data, datatype, spacing=(1, 1, 1), slope=1.0, inter=0.0, big=False, gz=False, truncate=0):
    """A NIfTI-1 file of data ([z][y][x]) with the given datatype code, the
    voxels 352 bytes in; big: big-endian; gz: gzip-compressed; truncate:
    that many bytes cut from its end."""
    e = ">" if big else "<"
    nz, ny, nx = data.shape
    hdr = bytearray(348)
    struct.pack_into(e + "i", hdr, 0, 348)
    struct.pack_into(e + "8h", hdr, 40, 3, nx, ny, nz, 1, 1, 1, 1)
    bitpix = data.dtype.itemsize * 8
    struct.pack_into(e + "hh", hdr, 70, datatype, bitpix)
    struct.pack_into(e + "8f", hdr, 76, 1, *spacing, 1, 1, 1, 1)
    struct.pack_into(e + "fff", hdr, 108, 352.0, slope, inter)
    hdr[344:348] = b"n+1\0"
    body = bytes(hdr) + b"\0" * 4 + data.astype(data.dtype.newbyteorder(e)).tobytes()
    if truncate:
        body = body[:-truncate]
    (gzip.open if gz else open)(path, "wb").write(body)
