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

import operator

from llvmlite import ir
from numba import types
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
    """Lane by lane: ``a`` where ``s > 0`` (ordered: NaN is not), else ``b``."""
    if not (s == f64x8 and a == f64x8 and b == f64x8):
        return None

    def codegen(context, builder, sig, args):
        zero = ir.Constant(_VT, [0.0] * LANES)
        return builder.select(builder.fcmp_ordered(">", args[0], zero), args[1], args[2])

    return f64x8(s, a, b), codegen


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
