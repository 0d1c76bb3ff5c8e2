"""Synchronisation between threads inside compiled code: atomic loads and stores of int64 counters
(acquire / release ordering, as C11 atomics give them) and yielding the processor while waiting.

numba offers no atomics on the CPU; these intrinsics emit LLVM's atomic load and store and a call
to POSIX ``sched_yield``, so one thread can publish how far it has got and another wait for it
without the compiler caching the value or reordering the data written before it.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from colorproc.jit import njit

#: int64 slots between two counters of a progress array (one 64-byte cache line each: no false sharing).
STRIDE = 8


def _counter_types(arr, idx, value=None) -> bool:
    """An int64 array, an integer index (and an integer value): the counters' signature."""
    return (isinstance(arr, types.Array) and arr.dtype == types.int64 and isinstance(idx, types.Integer)
            and (value is None or isinstance(value, types.Integer)))


def _slot(context, builder, sig, args):
    """The pointer to ``arr[idx]`` (no wraparound) and, for three arguments, the value as int64."""
    aryty = sig.args[0]
    ary = context.make_array(aryty)(context, builder, args[0])
    ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]], wraparound=False)
    val = context.cast(builder, args[2], sig.args[2], types.int64) if len(args) > 2 else None
    return ptr, val


@intrinsic
def _load_acquire(typingctx, arr, idx):
    """``arr[idx]`` (int64 array) as an atomic load with acquire ordering."""
    if not _counter_types(arr, idx):
        return None

    def codegen(context, builder, sig, args):
        ptr, _ = _slot(context, builder, sig, args)
        return builder.load_atomic(ptr, "acquire", 8)

    return types.int64(arr, idx), codegen


@intrinsic
def _store_release(typingctx, arr, idx, value):
    """``arr[idx] = value`` (int64 array) as an atomic store with release ordering."""
    if not _counter_types(arr, idx, value):
        return None

    def codegen(context, builder, sig, args):
        ptr, val = _slot(context, builder, sig, args)
        builder.store_atomic(val, ptr, "release", 8)
        return context.get_dummy_value()

    return types.none(arr, idx, value), codegen


@intrinsic
def _fetch_add(typingctx, arr, idx, value):
    """``old = arr[idx]; arr[idx] += value; return old`` (int64 array) as one atomic operation."""
    if not _counter_types(arr, idx, value):
        return None

    def codegen(context, builder, sig, args):
        ptr, val = _slot(context, builder, sig, args)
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


