"""Compiled control laws: each law registers its own data type and three compiled functions.

A law is a frozen ``NamedTuple`` of plain arrays and numbers (its *data*) plus

- ``init(cd, q, qdot) -> s``: the flat controller state at the first sample;
- ``update(cd, ad, q, qdot, y_r, ydot_r, yddot_r, s) -> (u, u_ex, u_in, s_new, diag, status)``:
  one sample, pure (it must not modify ``s``, and every array it returns is new: never an
  input or an array of ``cd``, which the loop passes as uncounted views); ``u`` is the torque to hold, ``u_ex``/``u_in``
  its parts (``u_in`` is the internal-dynamics term of eq. 13, zero for most laws), ``diag``
  a flat row of diagnostics whose layout the law declares in its :class:`LawSpec`, and
  ``status`` a :mod:`flexarm.status` code (``OK``, ``SINGULAR_B``, ``TORQUE_NONFINITE``);
- ``truth(cd, qdd, u_ex, diag) -> row`` (optional): quantities that need the plant's true
  acceleration q̈ at the sample (the lumped unknown an estimator tracks); default none;
- ``truth_into(cd, qdd, u_ex, diag, out)`` (optional, with ``truth``): the same row written
  into ``out``, so that the loop allocates nothing for it;
- ``update_into(cd, ad, q, qdot, y_r, ydot_r, yddot_r, s, s_new, u, u_ex, u_in, diag) ->
  status`` (optional): ``update`` writing into the loop's arrays instead of returning new
  ones (the same values; ``s_new`` is a separate array and may be left unspecified when the
  status is not OK).  The closed loop uses it when given, so that a sample allocates nothing;
  without it the loop calls ``update`` and copies what it returns.

Every law's data must also have the fields the loop reads: ``Ts`` (s), ``k_delta`` and
``k_delta_dot`` ((n, N − n) internal-dynamics gains) and ``uin_continuous`` (bool: apply
``u_in`` continuously inside the RK4 stages instead of holding it with ``u_ex``).

The closed loop calls the generic :func:`law_init`, :func:`law_update` and
:func:`law_truth`; numba resolves them at compile time from the type of ``cd`` (one
specialisation per law, cached on disk like every other kernel).  See
``docs/architecture.md`` ("How to add a law").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numba.extending import overload


@dataclass(frozen=True)
class LawSpec:
    """What a compiled law declares about itself (Python side, for results and analysis).

    ``state_layout`` and ``diag_layout`` are ``(name, size)`` pairs in the order of the flat
    state and diagnostics rows; ``truth_names`` the ``(name, size)`` pairs of its truth row.
    ``active_state`` names the state blocks that the law actually uses (the others are
    constants: they are left out of closed-loop spectra).
    """

    name: str
    state_layout: tuple[tuple[str, int], ...]
    diag_layout: tuple[tuple[str, int], ...]
    truth_layout: tuple[tuple[str, int], ...] = ()
    active_state: tuple[str, ...] | None = None

    @property
    def n_state(self) -> int:
        return sum(s for _, s in self.state_layout)

    @property
    def n_diag(self) -> int:
        return sum(s for _, s in self.diag_layout)

    @property
    def n_truth(self) -> int:
        return sum(s for _, s in self.truth_layout)

    def split(self, layout: tuple[tuple[str, int], ...], rows: np.ndarray) -> dict:
        """Split a (K, width) array into named columns following ``layout``."""
        out, c = {}, 0
        for name, size in layout:
            out[name] = rows[:, c : c + size].copy()
            c += size
        return out

    def active_indices(self) -> np.ndarray:
        """Indices of the flat state that the law uses."""
        idx, c = [], 0
        for name, size in self.state_layout:
            if self.active_state is None or name in self.active_state:
                idx += list(range(c, c + size))
            c += size
        return np.array(idx, dtype=np.int64)


@dataclass(frozen=True)
class _Impl:
    init: object
    update: object
    truth: object
    update_into: object = None
    truth_into: object = None


_LAWS: dict[type, _Impl] = {}


@njit(nogil=True)  # not cached: it is compiled into each caller (see is_cacheable)
def _no_truth(cd, qdd, u_ex, diag):
    return np.zeros(0)


def register_law(
    data_type: type, *, init, update, truth=None, update_into=None, truth_into=None
) -> None:
    """Register the compiled functions of a law whose data has type ``data_type``."""
    if not (isinstance(data_type, type) and issubclass(data_type, tuple)):
        raise TypeError("register_law: data_type must be a NamedTuple class")
    if truth_into is not None and truth is None:
        raise TypeError("register_law: truth_into needs truth (the same row, as a new array)")
    _LAWS[data_type] = _Impl(
        init, update, truth if truth is not None else _no_truth, update_into, truth_into
    )


def is_registered(data) -> bool:
    """Whether ``data`` is the data of a registered compiled law."""
    return type(data) in _LAWS


def is_cacheable(data) -> bool:
    """Whether the compiled loop may be cached on disk for this law's data type.

    numba's cache index of a function stores the argument types of every specialisation
    and unpickles them all when it loads: a law type from a user's module would make every
    later process that cannot import that module fail to load the cache.  So only
    flexarm's own laws use the cached loop; a user's law gets an uncached twin of it
    (compiled once per process).
    """
    return type(data).__module__.startswith("flexarm.")


def _impl_for(cd):
    cls = getattr(cd, "instance_class", None)
    return _LAWS.get(cls)


def law_init(cd, q, qd):  # pragma: no cover - replaced by the overload in compiled code
    raise NotImplementedError


def law_update(cd, ad, q, qd, yr, ydr, yddr, s):  # pragma: no cover - see law_init
    raise NotImplementedError


def law_truth(cd, qdd, u_ex, diag):  # pragma: no cover - see law_init
    raise NotImplementedError


def law_update_into(
    cd, ad, q, qd, yr, ydr, yddr, s, s_new, u, u_ex, u_in, diag
):  # pragma: no cover
    raise NotImplementedError


def law_truth_into(cd, qdd, u_ex, diag, out):  # pragma: no cover - see law_init
    raise NotImplementedError


def _body(f, wrapper):
    """The overload's implementation: the law's own Python function when it is a numba
    dispatcher (its body is compiled into the caller; a wrapper that calls the dispatcher
    costs a call with every array of ``cd`` and ``ad`` reference-counted, ~0.3 µs a
    sample), else ``wrapper`` calling ``f``."""
    py = getattr(f, "py_func", None)
    return py if py is not None else wrapper


@overload(law_init)
def _ov_init(cd, q, qd):
    impl = _impl_for(cd)
    if impl is None:
        return None
    f = impl.init
    return _body(f, lambda cd, q, qd: f(cd, q, qd))


@overload(law_update)
def _ov_update(cd, ad, q, qd, yr, ydr, yddr, s):
    impl = _impl_for(cd)
    if impl is None:
        return None
    f = impl.update
    return _body(f, lambda cd, ad, q, qd, yr, ydr, yddr, s: f(cd, ad, q, qd, yr, ydr, yddr, s))


@overload(law_update_into, inline="always")
def _ov_update_into(cd, ad, q, qd, yr, ydr, yddr, s, s_new, u, u_ex, u_in, diag):
    impl = _impl_for(cd)
    if impl is None:
        return None
    if impl.update_into is not None:
        f = impl.update_into
        return _body(
            f,
            lambda cd, ad, q, qd, yr, ydr, yddr, s, s_new, u, u_ex, u_in, diag: f(
                cd, ad, q, qd, yr, ydr, yddr, s, s_new, u, u_ex, u_in, diag
            ),
        )

    def copy_out(cd, ad, q, qd, yr, ydr, yddr, s, s_new, u, u_ex, u_in, diag):
        uu, ue, ui, sn, dg, status = law_update(cd, ad, q, qd, yr, ydr, yddr, s)
        # (sizes as the law's LawSpec declares them; never beyond either array)
        for i in range(min(u.shape[0], uu.shape[0], ue.shape[0], ui.shape[0])):
            u[i] = uu[i]
            u_ex[i] = ue[i]
            u_in[i] = ui[i]
        for i in range(min(s_new.shape[0], sn.shape[0])):
            s_new[i] = sn[i]
        for i in range(min(diag.shape[0], dg.shape[0])):
            diag[i] = dg[i]
        return status

    return copy_out


@overload(law_truth, inline="always")
def _ov_truth(cd, qdd, u_ex, diag):
    impl = _impl_for(cd)
    if impl is None:
        return None
    f = impl.truth
    return _body(f, lambda cd, qdd, u_ex, diag: f(cd, qdd, u_ex, diag))


@overload(law_truth_into, inline="always")
def _ov_truth_into(cd, qdd, u_ex, diag, out):
    impl = _impl_for(cd)
    if impl is None:
        return None
    if impl.truth_into is not None:
        f = impl.truth_into
        return _body(f, lambda cd, qdd, u_ex, diag, out: f(cd, qdd, u_ex, diag, out))

    def copy_out(cd, qdd, u_ex, diag, out):
        tr = law_truth(cd, qdd, u_ex, diag)
        for i in range(min(out.shape[0], tr.shape[0])):
            out[i] = tr[i]

    return copy_out


def _py_init(cd, q, qd):
    return law_init(cd, q, qd)


def _py_update(cd, ad, q, qd, yr, ydr, yddr, s):
    return law_update(cd, ad, q, qd, yr, ydr, yddr, s)


def _py_truth(cd, qdd, u_ex, diag):
    return law_truth(cd, qdd, u_ex, diag)


_CACHED = tuple(njit(cache=True, nogil=True)(f) for f in (_py_init, _py_update, _py_truth))
_UNCACHED = tuple(njit(nogil=True)(f) for f in (_py_init, _py_update, _py_truth))


def _pick(cd):
    return _CACHED if is_cacheable(cd) else _UNCACHED


def py_init(cd, q, qd):
    """:func:`law_init` called from Python."""
    return _pick(cd)[0](cd, q, qd)


def py_update(cd, ad, q, qd, yr, ydr, yddr, s):
    """:func:`law_update` called from Python."""
    return _pick(cd)[1](cd, ad, q, qd, yr, ydr, yddr, s)


def py_truth(cd, qdd, u_ex, diag):
    """:func:`law_truth` called from Python."""
    return _pick(cd)[2](cd, qdd, u_ex, diag)
