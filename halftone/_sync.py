"""Synchronisation between threads inside compiled code: atomic loads and stores of int64 counters
(acquire / release ordering, as C11 atomics give them) and yielding the processor while waiting.

numba offers no atomics on the CPU; these intrinsics emit LLVM's atomic load and store and a call
to POSIX ``sched_yield``, so one thread can publish how far it has got and another wait for it
without the compiler caching the value or reordering the data written before it.
"""

from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

#: int64 slots between two counters of a progress array (one 64-byte cache line each: no false sharing).
STRIDE = 8


@intrinsic
def _load_acquire(typingctx, arr, idx):
    """``arr[idx]`` (int64 array) as an atomic load with acquire ordering."""
    if not (isinstance(arr, types.Array) and arr.dtype == types.int64 and isinstance(idx, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        aryty = sig.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]], wraparound=False)
        return builder.load_atomic(ptr, "acquire", 8)

    return types.int64(arr, idx), codegen


@intrinsic
def _store_release(typingctx, arr, idx, value):
    """``arr[idx] = value`` (int64 array) as an atomic store with release ordering."""
    if not (isinstance(arr, types.Array) and arr.dtype == types.int64 and isinstance(idx, types.Integer)
            and isinstance(value, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        aryty = sig.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]], wraparound=False)
        val = context.cast(builder, args[2], sig.args[2], types.int64)
        builder.store_atomic(val, ptr, "release", 8)
        return context.get_dummy_value()

    return types.none(arr, idx, value), codegen


@intrinsic
def _fetch_add(typingctx, arr, idx, value):
    """``old = arr[idx]; arr[idx] += value; return old`` (int64 array) as one atomic operation."""
    if not (isinstance(arr, types.Array) and arr.dtype == types.int64 and isinstance(idx, types.Integer)
            and isinstance(value, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        aryty = sig.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]], wraparound=False)
        val = context.cast(builder, args[2], sig.args[2], types.int64)
        return builder.atomic_rmw("add", ptr, val, "acq_rel")

    return types.int64(arr, idx, value), codegen


@intrinsic
def _yield(typingctx):
    """Give up the processor (POSIX ``sched_yield``): a waiting thread lets the one it waits for run."""

    def codegen(context, builder, sig, args):
        fnty = ir.FunctionType(ir.IntType(32), [])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "sched_yield")
        builder.call(fn, [])
        return context.get_dummy_value()

    return types.none(), codegen


@njit(cache=True, nogil=True)
def _wait(prog, band, need):  # pragma: no cover - compiled
    """Until band ``band`` has finished ``need`` columns of its last row (band -1: nothing to wait for)."""
    if band < 0:
        return
    spins = 0
    while _load_acquire(prog, band * STRIDE) < need:
        spins += 1
        if spins > 64:
            _yield()


