"""L2.10: flexarm against an independent symbolic model (tests/reference/sympy_model.py).

The sympy model derives M from the positions along the deflected links (docs/model.md §2–4 kinematics),
the Coriolis/centrifugal vector from the Euler-Lagrange equations of that M, and the gravity
potential; "first_order" truncates M's and U's Taylor series in δ after the linear term.  It
gets only numbers from flexarm: lengths, densities, hubs, payload and the modal data
φ(l), φ'(l), ∫ρφ, ∫ρxφ, ∫ρφφ (the integrals by its own composite Gauss rule of
``LinkModes.shapes``).
"""

from __future__ import annotations

import ast
import inspect

import numpy as np
import pytest
import tolerances as tol
from reference import sympy_model as sm
from reference.arms import GRAVITY, general_arm, random_state
from reference.quadrature import composite_gauss

CASES = [
    (n, m, inertia)
    for n, m in ((1, 1), (1, 2), (2, 1), (2, 2), (3, 1))
    for inertia in ("first_order", "full")
]
N_STATES = 100


def numbers_of(arm) -> sm.Numbers:
    p = arm.params
    e, g, v, w, Z = [], [], [], [], []
    for md, lk in zip(arm.modes, p.links, strict=True):
        x, wq = composite_gauss(lk.length, panels=12, nodes=20)
        phi = md.shapes(x)
        e.append(md.shapes(lk.length)[:, 0])
        g.append(md.shapes(lk.length, 1)[:, 0])
        v.append(lk.rho * phi @ wq)
        w.append(lk.rho * phi @ (wq * x))
        Z.append(lk.rho * (phi * wq) @ phi.T)
    return sm.Numbers(
        length=tuple(lk.length for lk in p.links),
        rho=tuple(lk.rho for lk in p.links),
        hub_mass=tuple(lk.hub_mass for lk in p.links),
        hub_inertia=tuple(lk.hub_inertia for lk in p.links),
        payload_mass=p.payload_mass,
        payload_inertia=p.payload_inertia,
        gravity=p.gravity,
        e=tuple(e),
        g=tuple(g),
        v=tuple(v),
        w=tuple(w),
        Z=tuple(Z),
    )


@pytest.fixture(scope="session")
def sympy_arms():
    """Lambdified symbolic models, derived once per session (sympy_model.derive is cached)."""
    out = {}
    for n, m, inertia in CASES:
        arm = general_arm(n, m, inertia, GRAVITY)
        out[(n, m, inertia)] = (arm, sm.SympyArm(numbers_of(arm), n, m, inertia))
    return out


@pytest.mark.parametrize(("n", "m", "inertia"), CASES)
def test_against_sympy_model(n, m, inertia, sympy_arms, rng, figures):
    arm, ref = sympy_arms[(n, m, inertia)]
    err = {"M": 0.0, "S": 0.0, "G": 0.0, "U": 0.0, "T": 0.0}
    for _ in range(N_STATES):
        q, qd = random_state(arm, rng)
        M, Mr = arm.mass_matrix(q), ref.mass_matrix(q)
        S, Sr = arm.bias_forces(q, qd), ref.bias_forces(q, qd)
        G, Gr = arm.gravity_forces(q), ref.gravity_forces(q)
        Ug = arm.potential_energy(q) - 0.5 * q @ arm.stiffness_matrix() @ q
        err["M"] = max(err["M"], np.abs(M - Mr).max() / np.abs(Mr).max())
        # S relative to its own size, floored at 1e-3 of the scale ‖M‖ ‖q̇‖² (S vanishes
        # identically for the first-order single link, where only round-off is compared)
        s_scale = max(np.abs(Sr).max(), 1e-3 * np.abs(Mr).max() * np.abs(qd).max() ** 2)
        err["S"] = max(err["S"], np.abs(S - Sr).max() / s_scale)
        err["G"] = max(err["G"], np.abs(G - Gr).max() / np.abs(Gr).max())
        err["U"] = max(err["U"], abs(Ug - ref.gravity_potential(q)) / (GRAVITY * np.abs(Gr).max()))
        T, Tr = arm.kinetic_energy(q, qd), ref.kinetic_energy(q, qd)
        err["T"] = max(err["T"], abs(T - Tr) / Tr)
    for k, val in err.items():
        figures.worst(f"sympy max relative difference {k} ({inertia})", val, where=f"n={n} m={m}")
    assert max(err.values()) <= tol.SYMPY, err


def test_sympy_model_is_independent_of_flexarm():
    """Tautology guard (docs/verification.md L7.32): the reference imports neither flexarm nor its kernels."""
    tree = ast.parse(inspect.getsource(sm))
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module or "")
    assert not any(name.split(".")[0] == "flexarm" for name in imported), imported
    assert "_kernels" not in inspect.getsource(sm)


def test_sympy_comparison_can_fail(sympy_arms, rng):
    """The comparison discriminates: the two inertia models differ at δ ≠ 0 by far more than
    the tolerance, and so does a reference with a wrong payload inertia."""
    arm_fo, ref_fo = sympy_arms[(2, 2, "first_order")]
    arm_full, ref_full = sympy_arms[(2, 2, "full")]
    nums = numbers_of(arm_full)
    wrong = sm.SympyArm(
        sm.Numbers(**{**nums.__dict__, "payload_inertia": 1.01 * nums.payload_inertia}),
        2,
        2,
        "full",
    )
    q, _ = random_state(arm_full, rng)
    Mfo, Mfull = ref_fo.mass_matrix(q), ref_full.mass_matrix(q)
    assert np.abs(Mfo - Mfull).max() / np.abs(Mfull).max() > 1e3 * tol.SYMPY
    assert np.abs(arm_fo.mass_matrix(q) - Mfull).max() / np.abs(Mfull).max() > 1e3 * tol.SYMPY
    assert (
        np.abs(wrong.mass_matrix(q) - arm_full.mass_matrix(q)).max() / np.abs(Mfull).max()
        > 1e3 * tol.SYMPY
    )
