"""Typed C buffers of an FMU's inputs and outputs: the hot path of
:class:`~onorbit_cosim.cosim.fmu.FmuSlave`.

Value references and ``ctypes`` buffers are built once (at ``enter_initialization_mode``);
the ports' arrays are numpy views into them, so one step is one ``fmi?Set*`` / ``fmi?Get*``
call per variable type and no Python-level copy. When no buffer is a String or Binary one,
FmuSlave hands these same buffers to the C helper of :mod:`~onorbit_cosim.cosim.fmu_step`,
which makes a step's sets, doStep and gets (or ``update_outputs``' sets and gets) in one
call from Python, with the converters of the other types (:attr:`TypedBuffer.call`'s third
item) run before the call (sets) and after it (gets); otherwise (and without a C compiler)
the calls below are made one by one.

The FMU's C functions are called directly (:func:`c_function`: function objects of our own,
not fmpy's), with argument tuples built once: the instance handle (``c_void_p``), the
value-reference and value arrays, the counts as ``c_size_t``. ctypes passes ctypes objects
as they are; fmpy's functions have ``argtypes``, which convert every argument at every call
(about half the cost of an ``fmi2GetReal`` from Python, benchmarks/bench_native_fmus.py)."""

from __future__ import annotations

import ctypes

import numpy as np

from .fmu_description import FMI_CTYPES


def ctype_of(fmi3: bool, type_name: str):
    if type_name == "Boolean" and fmi3:
        return ctypes.c_bool
    if type_name == "Enumeration" and fmi3:
        return ctypes.c_int64
    return FMI_CTYPES[type_name][0]


def c_function(lib, name: str):
    """The FMU library's C function ``name`` as a ctypes function object of its own, without
    ``argtypes`` (``restype``: the FMI status, an int); fmpy's object of the same function
    keeps its ``argtypes`` for fmpy's own calls. It must be called with ctypes objects of
    the C parameter types only (pointer parameters: ctypes arrays, ``pointer()`` or
    ``byref()``; ``size_t``: ``c_size_t``; ``double``: ``c_double``; the handle: ``c_void_p``),
    which ctypes passes unconverted and unchecked: only this module and
    :class:`~onorbit_cosim.cosim.fmu.FmuSlave` build those arguments."""
    fn = lib._FuncPtr((name, lib))
    fn.restype = ctypes.c_int
    fn.__name__ = name  # error messages name the FMI function
    return fn


def fn_suffix(fmi3: bool, type_name: str) -> str:
    """The ``fmi?Get<suffix>`` name of a variable type."""
    if not fmi3:
        return "Integer" if type_name == "Enumeration" else type_name
    return "Int64" if type_name == "Enumeration" else type_name



class TypedBuffer:
    """One FMI type's value references and values, with the views the ports use.

    Float64 / Int64 / UInt64: the ports view the C buffer itself (no copy, exact). Other
    numeric types and Boolean: a float64 array, converted at the call. String / Binary:
    an object array of ``str`` / ``bytes``, converted at the call (the encoded values are
    kept alive until the next call, as the FMI functions only borrow them)."""

    def __init__(self, lib, component: ctypes.c_void_p, fmi3: bool, type_name: str,
                 direction: str, elements):
        suffix = fn_suffix(fmi3, type_name)
        prefix = "fmi3" if fmi3 else "fmi2"
        self.fn = c_function(lib, f"{prefix}{direction}{suffix}")
        self.fmi3 = fmi3
        self.direction = direction
        vrs = [e.variable.valueReference for e in elements]
        self.n_vr = len(vrs)
        self.n_values = sum(e.count for e in elements)
        self.vr = (ctypes.c_uint * self.n_vr)(*vrs)
        self.sizes = None
        self._keep: list = []
        if type_name in ("String", "Binary"):
            self.kind = type_name.lower()
            if type_name == "String":
                self.cbuf = (ctypes.c_char_p * self.n_values)()
                fill = ""
            else:
                from fmpy.fmi3 import fmi3Binary

                self.cbuf = (fmi3Binary * self.n_values)()
                self.sizes = (ctypes.c_size_t * self.n_values)()
                fill = b""
            self.values = np.empty(self.n_values, dtype=object)
            self.values[:] = [fill] * self.n_values
            self.typed = None
            self._bind(component)
            return
        ctype = ctype_of(fmi3, type_name)
        self.cbuf = (ctype * self.n_values)()
        typed = np.ctypeslib.as_array(self.cbuf)
        self.kind = FMI_CTYPES[type_name][1]
        if ctype is ctypes.c_double or type_name in ("Int64", "UInt64"):
            self.values = typed  # the ports view the C buffer itself: no copy
            self.typed = None
        else:
            self.values = np.zeros(self.n_values)
            self.typed = typed
        self._bind(component)

    def _bind(self, component: ctypes.c_void_p) -> None:
        """``self.args``: the C function's arguments (ctypes objects, built once);
        ``self.call``: (C function, its arguments, converter or None) for the hot path."""
        n_vr, n_values = ctypes.c_size_t(self.n_vr), ctypes.c_size_t(self.n_values)
        if self.sizes is not None:
            args = (component, self.vr, n_vr, self.sizes, self.cbuf, n_values)
        else:
            args = (component, self.vr, n_vr, self.cbuf)
            if self.fmi3:
                args += (n_values,)
        conv = None
        if self.kind in ("string", "binary"):
            conv = self._to_c if self.direction == "Set" else self._from_c
        elif self.typed is not None:
            conv = self._to_typed if self.direction == "Set" else self._from_typed
        self.args = args
        self.call = (self.fn, args, conv)

    def _to_typed(self) -> None:
        if self.kind == "bool":
            np.not_equal(self.values, 0.0, out=self.typed)
        elif self.kind == "int":
            np.copyto(self.typed, np.rint(self.values), casting="unsafe")
        else:
            np.copyto(self.typed, self.values, casting="same_kind")

    def _from_typed(self) -> None:
        np.copyto(self.values, self.typed, casting="unsafe")

    def _to_c(self) -> None:
        if self.kind == "string":
            self._keep = [str(x).encode("utf-8") for x in self.values]
            for i, b in enumerate(self._keep):
                self.cbuf[i] = b
            return
        self._keep = []
        for i, x in enumerate(self.values):
            data = bytes(x)
            buf = (ctypes.c_uint8 * max(1, len(data))).from_buffer_copy(data or b"\0")
            self._keep.append(buf)
            self.cbuf[i] = ctypes.cast(buf, type(self.cbuf[i]))
            self.sizes[i] = len(data)

    def _from_c(self) -> None:
        if self.kind == "string":
            for i in range(self.n_values):
                b = self.cbuf[i]
                self.values[i] = b.decode("utf-8", "replace") if b is not None else ""
            return
        for i in range(self.n_values):
            ptr, n = self.cbuf[i], self.sizes[i]
            self.values[i] = ctypes.string_at(ptr, n) if (n and ptr) else b""

    def push(self) -> int:
        if self.kind in ("string", "binary"):
            self._to_c()
        elif self.typed is not None:
            self._to_typed()
        return self.fn(*self.args)

    def pull(self) -> int:
        st = self.fn(*self.args)
        if st <= 1:
            if self.kind in ("string", "binary"):
                self._from_c()
            elif self.typed is not None:
                self._from_typed()
        return st

