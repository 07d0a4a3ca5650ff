"""numba helpers of the compiled loops: array views without a reference count.

numba gives array values an atomic reference-count increment and decrement wherever it
cannot prove them redundant (it can inside one basic block, or around a leaf function with
a single exit).  In the closed loop's sample loop they cost more than a third of a run
(measured with ``perf``: the ``lock incq``/``lock decq`` of NRT_incref/NRT_decref).  A
view made by :func:`raw` has no count (a null meminfo), so those operations are a null
test.  Such a view is valid only while the array it was made from is alive: a function
that makes them keeps every owner alive to its end (:func:`keep`), never returns them,
and never hands them to code that could keep them.
"""

from __future__ import annotations

from numba import carray, njit, types
from numba.extending import intrinsic


@intrinsic
def _data_ptr(typingctx, arr):
    """The data pointer of an array (for :func:`raw`)."""
    sig = types.CPointer(arr.dtype)(arr)

    def codegen(context, builder, signature, args):
        return context.make_array(signature.args[0])(context, builder, args[0]).data

    return sig, codegen


@njit(cache=True, nogil=True, inline="always")
def raw(a):
    """A view of ``a`` without its reference count (same type, same memory).

    numba gives array values an atomic reference-count increment and decrement wherever
    it cannot prove them redundant, and in the sample loop those cost more than a third
    of the run; on a view without a count (a null meminfo) they are a null test.  Valid
    only while ``a`` itself is alive: the loop keeps every owner alive to its end.
    """
    return carray(_data_ptr(a), a.shape)


@njit(cache=True, nogil=True)
def keep(*arrays):
    """Nothing: called at the end of a function so that the owners of its raw views live
    to there."""
    return len(arrays)


@intrinsic
def uncounted(typingctx, tup):
    """A copy of the record ``tup`` (a named tuple) whose array fields are :func:`raw`
    views: passing it to a compiled function costs no reference counting of its arrays.
    Valid while ``tup`` is alive; a function given it must not return its arrays."""
    if not isinstance(tup, types.BaseTuple):
        return None
    sig = tup(tup)

    def codegen(context, builder, signature, args):
        ty = signature.args[0]
        val = args[0]
        for i, mty in enumerate(ty.types):
            if isinstance(mty, types.Array):
                ary = context.make_array(mty)(context, builder, builder.extract_value(val, i))
                ary.meminfo = ary.meminfo.type(None)
                val = builder.insert_value(val, ary._getvalue(), i)
        return val

    return sig, codegen
