"""Plain-data serialisation of the pythonfmu FMUs' state (no pickle: nothing in the bytes can run).

Format: ``BBFMUPY`` + format version (1 byte) + identity length (4 bytes, little endian) +
identity (UTF-8: the FMU class and a hash of its variable layout) + body length (8 bytes) +
body (UTF-8 JSON). The body encodes the state's values with explicit type tags; the only
objects it can rebuild are instances of classes defined in the project's own packages that are
already imported (the library objects and their parameter dataclasses), numpy arrays of
numeric dtypes and ctypes structures of those packages. Anything else, a non-finite number, a
size that does not match or another FMU's identity is a ``ValueError`` naming the problem.
"""

from __future__ import annotations

import base64
import ctypes
import dataclasses
import json
import math
import struct
import sys

import numpy as np

__all__ = ["to_bytes", "from_bytes", "FORMAT_VERSION"]

MAGIC = b"BBFMUPY"
FORMAT_VERSION = 1
#: packages whose classes a state may contain
PACKAGES = ("plant", "controller", "observer", "fmus")
_NUMERIC = set("biuf")  # numpy dtype kinds allowed in arrays


def _class_name(cls):
    return f"{cls.__module__}:{cls.__qualname__}"


def _lookup(name):
    """The class ``module:Qualname`` of an already imported project module, else ValueError."""
    module, _, qual = name.partition(":")
    if module.split(".")[0] not in PACKAGES or module not in sys.modules:
        raise ValueError(f"the FMU state names a class outside the project's packages: {name!r}")
    obj = sys.modules[module]
    for part in qual.split("."):
        obj = getattr(obj, part, None)
    if not isinstance(obj, type) or obj.__module__ != module:
        raise ValueError(f"the FMU state names an unknown class {name!r}")
    return obj


def _encode(v):
    """Plain data of ``v``: JSON scalars as they are, containers and arrays and project objects
    as tagged dicts (``l``, ``t``, ``s``, ``d``; ``a`` arrays; ``c`` ctypes structures; ``o``
    objects)."""
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        if not math.isfinite(v):
            raise ValueError(f"the FMU state holds a non-finite number {v!r}")
        return float(v)
    for cls, tag in _CONTAINERS:
        if isinstance(v, cls):
            items = sorted(v, key=repr) if tag == "s" else v
            return {
                tag: [[_encode(k), _encode(x)] for k, x in v.items()] if tag == "d" else [_encode(x) for x in items]
            }
    if isinstance(v, np.ndarray):
        return _encode_array(v)
    return _encode_object(v)


#: container types and their tags (dict items as [key, value] pairs, sets in a fixed order)
_CONTAINERS = ((list, "l"), (tuple, "t"), ((set, frozenset), "s"), (dict, "d"))


def _encode_array(v):
    if v.dtype.kind not in _NUMERIC:
        raise ValueError(f"the FMU state holds an array of dtype {v.dtype}")
    if v.dtype.kind == "f" and not np.all(np.isfinite(v)):
        raise ValueError("the FMU state holds an array with non-finite values")
    order = "F" if v.flags.f_contiguous and not v.flags.c_contiguous else "C"  # layout changes BLAS rounding
    return {
        "a": v.dtype.str,
        "shape": list(v.shape),
        "order": order,
        "b": base64.b64encode(v.tobytes(order=order)).decode(),
    }


def _encode_object(v):
    """A ctypes structure by its bytes, a project object by its fields (only the project's classes)."""
    cls = type(v)
    if cls.__module__.split(".")[0] not in PACKAGES:
        raise ValueError(f"the FMU state cannot hold a {_class_name(cls)}")
    if isinstance(v, ctypes.Structure):
        return {"c": _class_name(cls), "b": base64.b64encode(bytes(v)).decode()}
    if dataclasses.is_dataclass(v):
        fields = {f.name: getattr(v, f.name) for f in dataclasses.fields(v)}
    else:
        getstate = getattr(cls, "__getstate__", None)
        own = getstate is not None and getstate is not getattr(object, "__getstate__", None)
        fields = v.__getstate__() if own else vars(v)
    return {"o": _class_name(cls), "v": {k: _encode(x) for k, x in fields.items()}}


def _decode(v):
    """The value that :func:`_encode` made plain; anything it cannot have made is a ``ValueError``."""
    if not isinstance(v, dict):
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError("the FMU state holds a non-finite number")
        if v is not None and not isinstance(v, (bool, int, float, str)):
            raise ValueError(f"the FMU state holds an unexpected value {v!r}")
        return v
    if len(v) == 1 and next(iter(v)) in _DECODE_CONTAINERS:
        ((tag, items),) = v.items()
        return _DECODE_CONTAINERS[tag](items)
    decode = _DECODE_TAGGED.get(frozenset(v))
    if decode is None:
        raise ValueError(f"the FMU state holds an unknown entry with keys {sorted(v)}")
    return decode(v)


_DECODE_CONTAINERS = {
    "l": lambda items: [_decode(x) for x in items],
    "t": lambda items: tuple(_decode(x) for x in items),
    "s": lambda items: {_decode(x) for x in items},
    "d": lambda items: {_decode(k): _decode(x) for k, x in items},
}


def _decode_array(v):
    dtype = np.dtype(v["a"])
    if dtype.kind not in _NUMERIC:
        raise ValueError(f"the FMU state holds an array of dtype {dtype}")
    data = base64.b64decode(v["b"], validate=True)
    shape = tuple(int(n) for n in v["shape"])
    if len(data) != dtype.itemsize * math.prod(shape):
        raise ValueError("the FMU state holds an array whose size does not match its shape")
    if v["order"] not in ("C", "F"):
        raise ValueError("the FMU state holds an array of unknown memory order")
    a = np.frombuffer(data, dtype=dtype).reshape(shape, order=v["order"]).copy(order=v["order"])
    if dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise ValueError("the FMU state holds an array with non-finite values")
    return a


def _decode_structure(v):
    cls = _lookup(v["c"])
    data = base64.b64decode(v["b"], validate=True)
    if not issubclass(cls, ctypes.Structure) or len(data) != ctypes.sizeof(cls):
        raise ValueError(f"the FMU state holds a {v['c']} of the wrong size")
    return cls.from_buffer_copy(data)


def _decode_object(v):
    cls = _lookup(v["o"])
    fields = {k: _decode(x) for k, x in v["v"].items()}
    obj = cls.__new__(cls)
    if hasattr(cls, "__setstate__") and cls.__setstate__ is not getattr(object, "__setstate__", None):
        obj.__setstate__(fields)
    else:
        obj.__dict__.update(fields)
    return obj


_DECODE_TAGGED = {
    frozenset({"a", "shape", "order", "b"}): _decode_array,
    frozenset({"c", "b"}): _decode_structure,
    frozenset({"o", "v"}): _decode_object,
}


def _reject_constant(name):
    raise ValueError(f"the FMU state holds a non-finite number ({name})")


def to_bytes(state, identity):
    """Serialise ``state`` (dicts, lists, numbers, arrays, project objects) for FMU ``identity``."""
    body = json.dumps(_encode(state), separators=(",", ":"), allow_nan=False).encode()
    ident = identity.encode()
    return MAGIC + bytes([FORMAT_VERSION]) + struct.pack("<I", len(ident)) + ident + struct.pack("<Q", len(body)) + body


def from_bytes(data, identity=None):
    """The state in ``data``, checked for format, version, identity (if given), size and
    finiteness; the identity read from the header is the state's ``"identity"``."""
    data = bytes(data)
    n = len(MAGIC)
    if data[:n] != MAGIC:
        raise ValueError("not a ballbot-fmi FMU state (wrong magic bytes)")
    if len(data) < n + 5 or data[n] != FORMAT_VERSION:
        raise ValueError(
            f"FMU state format {data[n] if len(data) > n else '?'} is not this FMU's format {FORMAT_VERSION}"
        )
    (m,) = struct.unpack_from("<I", data, n + 1)
    ident = data[n + 5 : n + 5 + m].decode("utf-8", "replace")
    if identity is not None and ident != identity:
        raise ValueError(f"the FMU state belongs to another FMU ({ident!r}, this FMU is {identity!r})")
    off = n + 5 + m
    if len(data) < off + 8:
        raise ValueError("the FMU state is truncated")
    (size,) = struct.unpack_from("<Q", data, off)
    body = data[off + 8 :]
    if len(body) != size:
        raise ValueError(f"the FMU state's body has {len(body)} bytes, its header says {size}")
    try:
        tree = json.loads(body.decode("utf-8"), parse_constant=_reject_constant)
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"the FMU state's body is not valid: {e}") from None
    state = _decode(tree)
    if not isinstance(state, dict) or state.get("identity") != ident:
        raise ValueError("the FMU state's body does not match its header")
    return state
