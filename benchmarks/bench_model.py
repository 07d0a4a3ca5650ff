"""Cost of one model evaluation: flexarm's compiled kernels versus plain numpy.

Run ``python benchmarks/bench_model.py`` (``--repeats 7`` by default).

For the paper arm (2 links x 2 modes, N = 6) and a 3-link x 3-mode arm (N = 12) it times,
per call, in microseconds:

* ``M``  : the mass matrix M(q),
* ``S``  : the Christoffel (Coriolis/centrifugal) terms S(q, q̇),
* ``q̈``  : the forward dynamics M⁻¹([τ; 0] − S − Dq̇ − Kq),

each three ways:

* ``numba loop``  : flexarm's kernel (``flexarm.model._kernels.mass_matrix``,
  ``bias_forces``, ``forward_dynamics``) called from inside a numba-compiled loop over
  64 random states, so no Python call overhead is counted (what the simulator pays),
* ``flexarm API`` : the Python-level methods ``FlexibleArm.mass_matrix``,
  ``bias_forces``, ``forward_dynamics`` (argument validation + dispatch included),
* ``numpy``       : the vectorised numpy reference of ``benchmarks/reference_numpy.py``.

Every variant is warmed up first (numba compilation or cache loading is reported
separately), then timed with ``time.perf_counter`` over blocks of calls (~0.1 s each,
the three variants interleaved); the table shows the median over ``--repeats`` blocks,
and the same ratios measured in process CPU time (``time.process_time``), which is less
sensitive to other load on a shared machine.  The numpy model is checked against flexarm
(relative error <= 1e-10) before anything is timed.

Two more tables (issue 6):

* **arm build**: wall time of ``FlexibleArm(paper_arm(n_modes=2, damping_ratio=0.02))``
  (parameters included) and of the 3-link x 3-mode arm; the first build in the process
  (quadrature table decoding, numba cache loading) is reported separately, then the
  median (and min) over ``--build-repeats`` builds;
* **fast forward dynamics**: per-call cost of the simulator's innermost call, the original
  ``forward_dynamics_fast`` (allocating) against ``forward_dynamics_fast_ws`` (caller's
  buffers), each in a numba loop over the same 64 states with the arm's arrays hoisted
  out of the loop; the cost of the loop alone (copying the state into the input buffers)
  is shown too, and subtracted in the "kernel only" column.  When the installed flexarm
  has no ``forward_dynamics_fast_ws`` (an older version) only the original is timed.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
from numba import njit
from reference_numpy import NumpyArm, arm_3x3, random_states, verify_model

import flexarm
from flexarm.model import _kernels as kn

N_STATES = 64


@njit
def _loop_fd(Q, QD, TAU, d, reps):
    acc = 0.0
    R = Q.shape[0]
    for it in range(reps):
        i = it % R
        qdd, ok = kn.forward_dynamics(Q[i], QD[i], TAU[i], d)
        acc += qdd[0] + ok
    return acc


@njit
def _loop_m(Q, QD, TAU, d, reps):
    acc = 0.0
    R = Q.shape[0]
    for it in range(reps):
        M = kn.mass_matrix(Q[it % R], d)
        acc += M[0, 0]
    return acc


@njit
def _loop_s(Q, QD, TAU, d, reps):
    acc = 0.0
    R = Q.shape[0]
    for it in range(reps):
        i = it % R
        S = kn.bias_forces(Q[i], QD[i], d)
        acc += S[0]
    return acc


@njit
def _loop_copy(Q, QD, TAU, d, reps):
    """The benchmark loop without any model call: copies the state into the buffers."""
    N, n = d.N, d.n
    q, qd, tau = np.empty(N), np.empty(N), np.empty(n)
    acc = 0.0
    R = Q.shape[0]
    for it in range(reps):
        i = it % R
        for k in range(N):
            q[k] = Q[i, k]
            qd[k] = QD[i, k]
        for k in range(n):
            tau[k] = TAU[i, k]
        acc += q[it % N] + qd[0] + tau[0]
    return acc


@njit
def _loop_fd_fast(Q, QD, TAU, d, reps):
    N, n = d.N, d.n
    ang, coef, nz_ij, nz_v, nz_blk, K, D = d.ang, d.coef, d.nz_ij, d.nz_v, d.nz_blk, d.K, d.D
    q, qd, tau = np.empty(N), np.empty(N), np.empty(n)
    acc = 0.0
    R = Q.shape[0]
    for it in range(reps):
        i = it % R
        for k in range(N):
            q[k] = Q[i, k]
            qd[k] = QD[i, k]
        for k in range(n):
            tau[k] = TAU[i, k]
        qdd, ok = kn.forward_dynamics_fast(q, qd, tau, n, ang, coef, nz_ij, nz_v, nz_blk, K, D)
        acc += qdd[0] + ok
    return acc


HAVE_WS = hasattr(kn, "forward_dynamics_fast_ws")
if HAVE_WS:

    @njit
    def _loop_fd_ws(Q, QD, TAU, d, reps):
        N, n = d.N, d.n
        ang, lp_r, lp_c, K, D = d.ang, d.lp_r, d.lp_c, d.K, d.D
        q, qd, tau = np.empty(N), np.empty(N), np.empty(n)
        ws = kn.fd_workspace(d)
        qdd = np.empty(N)
        acc = 0.0
        R = Q.shape[0]
        for it in range(reps):
            i = it % R
            for k in range(N):
                q[k] = Q[i, k]
                qd[k] = QD[i, k]
            for k in range(n):
                tau[k] = TAU[i, k]
            ok = kn.forward_dynamics_fast_ws(q, qd, tau, n, ang, lp_r, lp_c, K, D, ws, qdd)
            acc += qdd[0] + ok
        return acc


def calibrate(block, target_s=0.1):
    """Number of calls that makes ``block(reps)`` last about ``target_s``."""
    reps = 16
    while True:
        t0 = time.perf_counter()
        block(reps)
        dt = time.perf_counter() - t0
        if dt >= 0.02 or reps >= 1 << 24:
            break
        reps *= 4
    return max(16, int(reps * target_s / max(dt, 1e-9)))


def per_call_us(blocks, repeats):
    """Median per-call (wall, CPU) times in µs of every ``blocks[key](reps)``.

    The repeats are interleaved (round robin over the variants), so that a change of
    machine load affects every variant alike.
    """
    reps = {k: calibrate(b) for k, b in blocks.items()}
    wall = {k: [] for k in blocks}
    cpu = {k: [] for k in blocks}
    for _ in range(repeats):
        for k, block in blocks.items():
            w0, c0 = time.perf_counter(), time.process_time()
            block(reps[k])
            wall[k].append((time.perf_counter() - w0) / reps[k] * 1e6)
            cpu[k].append((time.process_time() - c0) / reps[k] * 1e6)
    return {k: (statistics.median(wall[k]), statistics.median(cpu[k])) for k in blocks}


def bench_arm(label, arm, repeats):
    print(f"\n{label}: {arm!r}, N = {arm.N}")
    verify_model(arm, count=20)
    model = NumpyArm(arm.data)
    states = random_states(arm.N, arm.n, N_STATES, np.random.default_rng(1))
    Q = np.ascontiguousarray([s[0] for s in states])
    QD = np.ascontiguousarray([s[1] for s in states])
    TAU = np.ascontiguousarray([s[2] for s in states])
    d = arm.data

    def py_block(fn):
        def block(reps):
            for it in range(reps):
                i = it % N_STATES
                fn(Q[i], QD[i], TAU[i])

        return block

    variants = {
        "M": (
            _loop_m,
            lambda q, qd, tau: arm.mass_matrix(q),
            lambda q, qd, tau: model.mass_matrix(q),
        ),
        "S": (
            _loop_s,
            lambda q, qd, tau: arm.bias_forces(q, qd),
            lambda q, qd, tau: model.bias_forces(q, qd),
        ),
        "q̈": (
            _loop_fd,
            lambda q, qd, tau: arm.forward_dynamics(q, qd, tau),
            lambda q, qd, tau: model.forward_dynamics(q, qd, tau),
        ),
    }
    rows = []
    for name, (loop, api, npy) in variants.items():
        loop(Q, QD, TAU, d, 1)  # warm-up (compilation is timed in compile_times)
        api(Q[0], QD[0], TAU[0])
        npy(Q[0], QD[0], TAU[0])
        t = per_call_us(
            {
                "nb": lambda reps, loop=loop: loop(Q, QD, TAU, d, reps),
                "api": py_block(api),
                "np": py_block(npy),
            },
            repeats,
        )
        rows.append((name, t["nb"], t["api"], t["np"]))
    print(
        f"  {'wall':4}{'numba loop':>12}{'flexarm API':>13}{'numpy':>11}"
        f"{'numpy/numba':>13}{'numpy/API':>11}   CPU-time ratios numpy/numba, numpy/API"
    )
    for name, (nb, nb_c), (api, api_c), (npy, np_c) in rows:
        print(
            f"  {name:<4}{nb:10.2f}µs{api:11.2f}µs{npy:9.1f}µs"
            f"{npy / nb:12.0f}x{npy / api:10.1f}x   {np_c / nb_c:8.0f}x, {np_c / api_c:.1f}x"
        )
    return rows


def bench_fast_fd(label, arm, repeats):
    """Per-call µs of the original fast forward dynamics and of the workspace variant."""
    d = arm.data
    states = random_states(arm.N, arm.n, N_STATES, np.random.default_rng(1))
    Q = np.ascontiguousarray([s[0] for s in states])
    QD = np.ascontiguousarray([s[1] for s in states])
    TAU = np.ascontiguousarray([s[2] for s in states])
    loops = {"loop alone": _loop_copy, "forward_dynamics_fast": _loop_fd_fast}
    if HAVE_WS:
        loops["forward_dynamics_fast_ws"] = _loop_fd_ws
        ref, _ = kn.forward_dynamics_fast(
            Q[0], QD[0], TAU[0], d.n, d.ang, d.coef, d.nz_ij, d.nz_v, d.nz_blk, d.K, d.D
        )
        out = np.empty(arm.N)
        kn.forward_dynamics_fast_ws(
            Q[0], QD[0], TAU[0], d.n, d.ang, d.lp_r, d.lp_c, d.K, d.D, kn.fd_workspace(d), out
        )
        assert np.abs(out - ref).max() <= 1e-13 * np.abs(ref).max()
    for loop in loops.values():
        loop(Q, QD, TAU, d, 1)
    t = per_call_us(
        {k: (lambda reps, loop=loop: loop(Q, QD, TAU, d, reps)) for k, loop in loops.items()},
        repeats,
    )
    base_w = t["loop alone"][0]
    print(f"\n{label}: fast forward dynamics (N = {arm.N}), per call in a numba loop")
    print(f"  {'':26}{'wall':>9}{'CPU':>9}{'kernel only (wall)':>20}")
    for k, (w, c) in t.items():
        extra = "" if k == "loop alone" else f"{w - base_w:17.3f}µs"
        print(f"  {k:<26}{w:7.3f}µs{c:7.3f}µs{extra}")
    if HAVE_WS:
        (ow, oc), (nw, nc) = t["forward_dynamics_fast"], t["forward_dynamics_fast_ws"]
        print(
            f"  ratio old/new: {ow / nw:.2f}x wall, {oc / nc:.2f}x CPU, "
            f"{(ow - base_w) / max(nw - base_w, 1e-9):.2f}x kernel only"
        )


def bench_build(repeats):
    """Arm construction: first build in the process, then the median over ``repeats``."""
    cases = {
        "FlexibleArm(paper_arm(2 modes))": lambda: flexarm.FlexibleArm(
            flexarm.paper_arm(n_modes=2, damping_ratio=0.02)
        ),
        "3 links x 3 modes": arm_3x3,
    }
    rows = []
    for label, make in cases.items():
        t0 = time.perf_counter()
        make()
        cold = time.perf_counter() - t0
        wall, cpu = [], []
        for _ in range(repeats):
            w0, c0 = time.perf_counter(), time.process_time()
            make()
            wall.append(time.perf_counter() - w0)
            cpu.append(time.process_time() - c0)
        rows.append((label, cold, statistics.median(wall), min(wall), statistics.median(cpu)))
    print(f"arm build, ms (first build in this process, then {repeats} builds)")
    print(f"  {'':34}{'first':>9}{'median':>9}{'min':>9}{'CPU med':>9}")
    for label, cold, med, lo, cpu in rows:
        print(f"  {label:<34}{cold * 1e3:9.2f}{med * 1e3:9.3f}{lo * 1e3:9.3f}{cpu * 1e3:9.3f}")
    return rows


def compile_times():
    """First calls (numba compilation, or loading numba's on-disk cache), in seconds."""
    out = {}
    t0 = time.perf_counter()
    arm = flexarm.FlexibleArm(flexarm.paper_arm(n_modes=2, damping_ratio=0.02))
    out["FlexibleArm(paper_arm) construction"] = time.perf_counter() - t0
    q, qd, tau = random_states(arm.N, arm.n, 1, np.random.default_rng(2))[0]
    for label, fn in (
        ("arm.mass_matrix, first call", lambda: arm.mass_matrix(q)),
        ("arm.bias_forces, first call", lambda: arm.bias_forces(q, qd)),
        ("arm.forward_dynamics, first call", lambda: arm.forward_dynamics(q, qd, tau)),
    ):
        t0 = time.perf_counter()
        fn()
        out[label] = time.perf_counter() - t0
    Q, QD, TAU = q[None].copy(), qd[None].copy(), tau[None].copy()
    for label, loop in (("M", _loop_m), ("S", _loop_s), ("q̈", _loop_fd)):
        t0 = time.perf_counter()
        loop(Q, QD, TAU, arm.data, 1)
        out[f"benchmark loop ({label}), first call"] = time.perf_counter() - t0
    return arm, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="flexarm model kernels versus numpy")
    ap.add_argument("--repeats", type=int, default=9, help="timed blocks per variant (median)")
    ap.add_argument("--build-repeats", type=int, default=51, help="arm builds timed (median)")
    args = ap.parse_args(argv)
    bench_build(args.build_repeats)
    print()
    arm, ct = compile_times()
    print("first calls (numba JIT, or numba cache load when the cache is valid), s:")
    for label, t in ct.items():
        print(f"  {label:<40}{t:8.3f}")
    print(f"\nper-call time, median of {args.repeats} blocks (time.perf_counter)")
    bench_arm("paper arm (2 links x 2 modes)", arm, args.repeats)
    bench_arm("3 links x 3 modes", arm_3x3(), args.repeats)
    bench_fast_fd("paper arm (2 links x 2 modes)", arm, args.repeats)
    bench_fast_fd("3 links x 3 modes", arm_3x3(), args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
