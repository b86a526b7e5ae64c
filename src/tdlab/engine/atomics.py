"""The one atomic operation the kernel needs: threads claiming the next agent of a shared queue.

Every thread of a population runs the same ``run_population`` over the same
list of agents and takes the next unclaimed one with :func:`claim` (an atomic
fetch-and-add on a shared counter), so a thread that finishes its agent early
takes another instead of waiting for a fixed share to end.  Which thread runs
an agent changes nothing in its results: an agent's arrays are its own and its
random streams are copied into the thread's buffers while it runs.
"""

from __future__ import annotations

from numba import njit, types
from numba.extending import intrinsic


@intrinsic
def _fetch_add(typingctx, counter, value):
    """``old = counter[0]; counter[0] += value; return old``, as one atomic instruction (LLVM ``atomicrmw add``)."""
    if not (isinstance(counter, types.Array) and counter.dtype == types.int64 and counter.ndim == 1
            and isinstance(value, types.Integer)):
        return None
    signature = types.int64(counter, types.int64)

    def codegen(context, builder, sig, args):
        array = context.make_array(sig.args[0])(context, builder, args[0])
        # Monotonic ordering: only the counter's own updates must not be lost; what an agent reads
        # was written before the threads started (or by the last chunk, which the caller joined).
        return builder.atomic_rmw("add", array.data, args[1], "monotonic")

    return signature, codegen


@njit(cache=True, forceinline=True)
def claim(counter):
    """The next position of the shared queue ``counter`` (int64[1], starts at 0): each position is handed out once."""
    return _fetch_add(counter, 1)
