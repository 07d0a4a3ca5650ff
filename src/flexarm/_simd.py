"""Eight float64 lanes as one numba value, for loops that advance several runs in lockstep.

numba has no vector type, and LLVM does not vectorise the short lane loops of such code by
itself (numba keeps LLVM's straight-line "SLP" vectoriser off, and a loop of a constant 8
iterations is unrolled before the loop vectoriser sees it).  :data:`f64x8` is an LLVM
``<8 x double>`` held in registers; its arithmetic is LLVM's vector ``fadd``, ``fsub``,
``fmul``, ``fdiv``, ``fneg`` and ``llvm.sqrt``: IEEE operations lane by lane, so each lane
is bitwise what the same scalar expression gives (numba asks for no floating-point
contraction, so no fused multiply-add appears on either side).  A CPU without 512-bit
vectors runs the same code on narrower registers.

Memory: :func:`vload`/:func:`vstore` move the eight consecutive elements ``a[i:i + 8]`` of
a 1-D float64 array (no bounds check: the caller owns the layout).  Operators ``+ - * /``
and unary ``-`` work between vectors and between a vector and a scalar (the scalar is
broadcast first, so ``s * v`` is lane by lane the scalar product ``s * v[l]``).
"""

from __future__ import annotations

import math
import operator

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic, models, overload, register_model

LANES = 8
_VT = ir.VectorType(ir.DoubleType(), LANES)


class F64x8(types.Type):
    """numba type of eight float64 lanes (an LLVM ``<8 x double>``)."""

    def __init__(self):
        super().__init__(name="F64x8")


f64x8 = F64x8()


@register_model(F64x8)
class _F64x8Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _VT)


def _ptr(context, builder, aty, a, i):
    arr = context.make_array(aty)(context, builder, a)
    return builder.bitcast(builder.gep(arr.data, [i]), _VT.as_pointer())


@intrinsic
def vload(typingctx, a, i):
    """The lanes ``a[i], ..., a[i + 7]`` of a 1-D float64 array."""
    if not (isinstance(a, types.Array) and a.dtype == types.float64 and a.ndim == 1):
        return None

    def codegen(context, builder, sig, args):
        return builder.load(_ptr(context, builder, sig.args[0], args[0], args[1]), align=8)

    return f64x8(a, i), codegen


@intrinsic
def vstore(typingctx, a, i, v):
    """``a[i:i + 8] = v``."""
    if not (isinstance(a, types.Array) and a.dtype == types.float64 and v == f64x8):
        return None

    def codegen(context, builder, sig, args):
        builder.store(args[2], _ptr(context, builder, sig.args[0], args[0], args[1]), align=8)
        return context.get_dummy_value()

    return types.none(a, i, v), codegen


@intrinsic
def vsplat(typingctx, x):
    """Every lane ``x``."""
    if not isinstance(x, types.Float | types.Integer | types.Boolean):
        return None

    def codegen(context, builder, sig, args):
        s = context.cast(builder, args[0], sig.args[0], types.float64)
        v = ir.Constant(_VT, ir.Undefined)
        for k in range(LANES):
            v = builder.insert_element(v, s, ir.Constant(ir.IntType(32), k))
        return v

    return f64x8(x), codegen


def _binary(name):
    @intrinsic
    def op(typingctx, a, b):
        if a != f64x8 or b != f64x8:
            return None

        def codegen(context, builder, sig, args):
            return getattr(builder, name)(args[0], args[1])

        return f64x8(a, b), codegen

    return op


vadd, vsub, vmul, vdiv = (_binary(n) for n in ("fadd", "fsub", "fmul", "fdiv"))


@intrinsic
def vneg(typingctx, a):
    """−a (the sign bit flipped, as scalar negation)."""
    if a != f64x8:
        return None

    def codegen(context, builder, sig, args):
        return builder.fneg(args[0])

    return f64x8(a), codegen


@intrinsic
def vsqrt(typingctx, a):
    """√a lane by lane (correctly rounded, as ``np.sqrt``)."""
    if a != f64x8:
        return None

    def codegen(context, builder, sig, args):
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(_VT, [_VT]), f"llvm.sqrt.v{LANES}f64"
        )
        return builder.call(fn, [args[0]])

    return f64x8(a), codegen


@intrinsic
def vpositive_or(typingctx, s, a, b):
    """Lane by lane: ``a`` where ``s > 0`` (ordered: NaN is not), else ``b``.  Also on three
    float64 scalars (one lane): the same compare and select, without a branch."""
    if s == f64x8 and a == f64x8 and b == f64x8:
        zero = ir.Constant(_VT, [0.0] * LANES)
        ty = f64x8
    elif s == types.float64 and a == types.float64 and b == types.float64:
        zero = ir.Constant(ir.DoubleType(), 0.0)
        ty = types.float64
    else:
        return None

    def codegen(context, builder, sig, args):
        return builder.select(builder.fcmp_ordered(">", args[0], zero), args[1], args[2])

    return ty(s, a, b), codegen


def _is_vec(x):
    return x == f64x8


def _is_num(x):
    return isinstance(x, types.Float | types.Integer)


def _arith(vop):
    def typer(a, b):
        if _is_vec(a) and _is_vec(b):
            return lambda a, b: vop(a, b)
        if _is_vec(a) and _is_num(b):
            return lambda a, b: vop(a, vsplat(b))
        if _is_num(a) and _is_vec(b):
            return lambda a, b: vop(vsplat(a), b)
        return None

    return typer


for _op, _iop, _vop in (
    (operator.add, operator.iadd, vadd),
    (operator.sub, operator.isub, vsub),
    (operator.mul, operator.imul, vmul),
    (operator.truediv, operator.itruediv, vdiv),
):
    overload(_op)(_arith(_vop))
    overload(_iop)(_arith(_vop))


@overload(operator.neg)
def _neg(a):
    if _is_vec(a):
        return lambda a: vneg(a)
    return None


# --- One kernel source for one lane and for eight ------------------------------------------
#
# A width-generic kernel is written once against *rows*: a row is either a 1-D float64
# array (one lane: element i is ``a[i]``, a float64) or a lane row ``(B, s)``, the tuple of
# a lane buffer and a slot offset (element i is the vector ``B[8(s + i): 8(s + i) + 8]``,
# an :data:`f64x8`).  numba compiles the one source once per kind of row, so the scalar
# kernel and its lane form are the same Python code (:func:`flexarm.model._kernels.fd_rows`,
# the RK4 tableau of :mod:`flexarm.sim._rk4`).  The accessors compile to the plain
# indexing or to one vector load/store (IR-inlined: no call, no reference count).  Each
# operation is, lane by lane, the scalar one, so a lane's result is bitwise the scalar
# kernel's.


def at(row, i):
    """Element ``i`` of ``row`` (a float64, or an f64x8 for a lane row)."""
    return row[i]


def put(row, i, v):
    """Set element ``i`` of ``row`` to ``v``."""
    row[i] = v


def at2(blocks, t, p, width):
    """Element ``p`` of block ``t`` of a table of blocks of ``width`` elements each: a 2-D
    array ``blocks[t, p]``, or a lane row whose slots hold the blocks one after the other."""
    return blocks[t, p]


def like(row, c):
    """The constant ``c`` at the width of ``row`` (a float64, or every lane ``c``)."""
    return float(c)


def sqrt_(x):
    """√x (correctly rounded, lane by lane)."""
    return math.sqrt(x) if x >= 0.0 else float("nan")


def positive_or(s, a, b):
    """``a`` where ``s > 0`` (ordered: NaN is not), else ``b``, lane by lane."""
    return a if s > 0.0 else b


def cos_sin_put(F, Fp, j, SA, a, x):
    """cos x and sin x into ``F[j], F[j + 1]`` and their derivatives −sin x, cos x into
    ``Fp[j], Fp[j + 1]``; a lane row also keeps x in ``SA[a]`` (the scalar libm calls run
    lane by lane, out of line, so that no vector variant of them can change a lane)."""
    c, s = math.cos(x), math.sin(x)
    F[j], F[j + 1], Fp[j], Fp[j + 1] = c, s, -s, c


def _is_lane_row(row):
    return (
        isinstance(row, types.BaseTuple)
        and len(row) == 2
        and isinstance(row[0], types.Array)
        and isinstance(row[1], types.Integer)
    )


def _is_row(row):
    return isinstance(row, types.Array) and row.ndim == 1


@overload(at, inline="always")
def _at(row, i):
    if _is_row(row):
        return lambda row, i: row[i]
    if _is_lane_row(row):
        return lambda row, i: vload(row[0], LANES * (row[1] + i))
    return None


@overload(put, inline="always")
def _put(row, i, v):
    if _is_row(row):

        def scalar(row, i, v):
            row[i] = v

        return scalar
    if _is_lane_row(row):
        return lambda row, i, v: vstore(row[0], LANES * (row[1] + i), v)
    return None


@overload(at2, inline="always")
def _at2(blocks, t, p, width):
    if isinstance(blocks, types.Array) and blocks.ndim == 2:
        return lambda blocks, t, p, width: blocks[t, p]
    if _is_lane_row(blocks):
        return lambda blocks, t, p, width: vload(blocks[0], LANES * (blocks[1] + t * width + p))
    return None


@overload(like, inline="always")
def _like(row, c):
    if _is_row(row):
        return lambda row, c: float(c)
    if _is_lane_row(row):
        return lambda row, c: vsplat(c)
    return None


@overload(sqrt_, inline="always")
def _sqrt(x):
    if isinstance(x, types.Float):
        return lambda x: np.sqrt(x)
    if _is_vec(x):
        return lambda x: vsqrt(x)
    return None


@overload(positive_or, inline="always")
def _positive_or(s, a, b):
    if s == types.float64 or _is_vec(s):
        return lambda s, a, b: vpositive_or(s, a, b)
    return None


@njit(cache=True, nogil=True, inline="never")
def _cos_sin_lane(x):
    """(cos x, sin x) of one lane: the scalar libm calls, kept out of line so that no
    vector variant of them can replace them."""
    return np.cos(x), np.sin(x)


@overload(cos_sin_put, inline="always")
def _cos_sin_put(F, Fp, j, SA, a, x):
    if _is_row(F):

        def scalar(F, Fp, j, SA, a, x):
            c, s = np.cos(x), np.sin(x)
            F[j] = c
            F[j + 1] = s
            Fp[j] = -s
            Fp[j + 1] = c

        return scalar
    if _is_lane_row(F):

        def lanes(F, Fp, j, SA, a, x):
            B = F[0]
            vstore(SA[0], LANES * (SA[1] + a), x)
            osa = LANES * (SA[1] + a)
            oc = LANES * (F[1] + j)
            op = LANES * (Fp[1] + j)
            for ln in range(LANES):
                c, s = _cos_sin_lane(B[osa + ln])
                B[oc + ln] = c
                B[oc + LANES + ln] = s
                B[op + ln] = -s
                B[op + LANES + ln] = c

        return lanes
    return None
