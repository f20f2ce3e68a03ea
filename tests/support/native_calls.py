"""A slave's native calls (``Slave.native_calls``) made as the master's compiled ticks make
them (``master_loop.c``, operations 12 and 13): the C function through ctypes, then the
slave's continuation where it does not return 1. For the tests that compare them with the
slave's ``do_step`` / ``update_outputs``."""

from __future__ import annotations

import ctypes

STEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double)
UPDATE = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double)


def native(slave):
    """``(do_step, update_outputs)`` through ``slave.native_calls()`` (None where the
    slave gives no C function for one of them)."""
    step, update = slave.native_calls()
    out = [None, None]
    if step is not None:
        fn, ctx, rest = step
        c_step = STEP(fn)

        def do_step(t, h):
            return True if c_step(ctx, t, h) == 1 else rest(t, h)

        out[0] = do_step
    if update is not None:
        fn_u, ctx_u, rest_u = update
        c_update = UPDATE(fn_u)

        def update_outputs(t):
            if c_update(ctx_u, t) != 1:
                rest_u(t)

        out[1] = update_outputs
    return tuple(out)
