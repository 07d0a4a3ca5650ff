"""Named tolerances of the physics tests, each with the reason for its size (style docs/verification.md L10).

All relative unless the name says otherwise.  EPS = 2.2e-16.  The model evaluates M, S and G
in O(N²)–O(N³) floating-point operations on numbers of similar size, so round-off on them is
a few hundred EPS; finite differences add their own truncation/round-off, stated per entry.
"""

from __future__ import annotations

import numpy as np

EPS = float(np.finfo(float).eps)

# --- generic ---------------------------------------------------------------------------------
#: The same quantity computed along two algebraically identical paths of O(10–100) flops on
#: O(1)-conditioned numbers (recomputed formulas, exact parameter bookkeeping).
ROUNDOFF = 1e-13
#: Results that pass through a dense solve or a symmetric eigensolve (N ≤ 20, cond(M) ≤ 5e4
#: in these tests): cond · N · EPS ≈ 2e-10 in the worst case, usually far less.
LINALG = 1e-9

# --- L1 model identities -------------------------------------------------------------------
#: M is symmetrised entry by entry in the kernel: any asymmetry above a few ulps is a bug.
M_SYMMETRY = 1e-14
#: 10 % tip deflection perturbs M by O(10 %); a factor of 2 on the rest bounds flags gross errors.
M_EIG_BOUND_FACTOR = 2.0
#: M, S and G evaluated at θ_1 and θ_1 + φ differ only by round-off in different trig arguments.
BASE_ROTATION = 1e-13
#: U_g(θ_1+ψ) = cos ψ U_g(θ_1) + sin ψ U_g(θ_1+π/2): three round-off-level evaluations of U_g.
GRAVITY_HARMONIC = 1e-13
#: 6th-order central differences with steps h·rate = 1e-2: truncation (1e-2)⁶/140 ≈ 1e-14,
#: round-off ≈ 2 EPS/(h·rate) ≈ 4e-14, relative to the natural scale of the derivative.
FD6 = 1e-10
#: The guide's target for the skew-symmetry residual |xᵀ(Ṁ−2C)x| / (|xᵀṀx| + ...) (Ṁ by FD6).
SKEW = 1e-9
#: The guide's target for the pointwise energy identity (dE/dt by FD6 with h·rate = 1e-3,
#: measured error ~1e-12, relative to the sum of the magnitudes of the power terms).
ENERGY_IDENTITY = 1e-9

# --- structure and modes ------------------------------------------------------------------
#: Modal integrals by an independent composite Gauss rule vs the model's 240-node rule:
#: both exact to round-off for βl ≤ 20, so the difference is round-off on O(1) sums.
MODAL_INTEGRAL = 1e-11
#: φ'''' = β⁴ φ and the tip conditions from the scaled closed-form derivatives; β⁴ amplifies
#: round-off of the O(1) shape terms at βl ≈ 12 (mode 4), so ~1e4 EPS relative to β⁴ max|φ|.
MODE_ODE = 1e-11
#: Clamped-free φ(l)² = 4: the normalisation integral by 240-node Gauss, round-off only.
CLAMPED_FREE_TIP = 1e-11
#: Published digits: De Luca–Siciliano print frequencies to 0.01 Hz and shapes to 0.001.
DS_FREQUENCY_HZ = 0.005 + 1e-9
DS_SHAPE = 0.0005 + 1e-9

# --- rigid limit ---------------------------------------------------------------------------
#: m = 0 against the textbook closed form (docs/model.md §2–4, docs/verification.md L1.6): round-off only.
RIGID = 1e-12

# --- Euler-Bernoulli -----------------------------------------------------------------------
#: The guide's βl table has 6 significant digits (5 decimals): half a unit of the last digit.
EB_TABLE_ABS = 5e-6 + 1e-12
#: frequency_roots (brentq, xtol 1e-15) vs 30-digit mpmath roots of the boundary matrix.
EB_ROOT = 1e-12
#: Exact clamped-mass modes of a single locked link: frequencies exact up to quadrature
#: and eigensolver round-off (docs/verification.md L2.8: 1e-8).
EB_EXACT_MODES = 1e-8
#: Published 5-digit static modal-sum ratios 0.97069 ... 0.99938 (docs/verification.md L2.9: 1e-5).
STATIC_RATIO_ABS = 1e-5
#: Dimensional scaling (L → 2L, EI → 4EI, ρ → 4ρ) leaves βl unchanged: round-off only.
SCALING = 1e-12
#: Static gravity deflection of a 1-link arm with 4 clamped-mass modes vs the exact
#: cantilever (self weight + tip mass): measured 1.8e-5; the modal series converges as ~m⁻⁴,
#: so 1e-4 leaves margin while catching a normalisation or load error (which is O(1)).
STATIC_GRAVITY_M4 = 1e-4

#: Limits of the tip-load equation at μ (or j) = 1e6: the distance to the limit is O(1/μ)
#: (measured 1.2e-7, 2.8e-8, 2.1e-7 for the three limits).
EB_LIMIT_1E6 = 1e-6
#: Rayleigh's tip-mass mode λ⁴ = 3/(μ + 33/140) is exact to O(1/μ²): measured 1.6e-9 at μ = 1e3.
EB_TIP_MODE = 1e-8
#: Roots by a fine sign scan + brentq of an independent float determinant (which loses
#: ~(βl)³ j EPS to cancellation at the large roots): measured 1e-11.
EB_SCAN = 1e-10
#: Uniform-load modal sum with 4 clamped-free modes vs ql⁴/(8EI): measured 4.2e-5 (error ~m⁻⁴).
STATIC_UNIFORM_M4 = 1e-4
#: Spec §4 quotes the paper arm's first locked-joint mode as "about 1.14 Hz" (3 digits).
SPEC_FIRST_MODE_HZ = 0.01

# --- frequencies and interlacing ------------------------------------------------------------
#: Interlacing inequalities from two generalised symmetric eigensolves (eigh): each
#: eigenvalue carries round-off ~ N EPS cond; 1e-10 relative is far above it.
INTERLACING = 1e-10
#: Free → locked as J_h grows 1e4-fold: the gap is O(J_rest/J_h), measured 1.2e-4 and 3.6e-4.
HUB_LIMIT = 1e-3
#: Full-model static deflection times EI at EI x 1000 vs the exact first-order limit:
#: the gap is O(δ/l) = O(1/EI) or smaller, measured ≤ 9.3e-5 relative.
STATIC_EI_LIMIT = 1e-3

# --- independent models ---------------------------------------------------------------------
#: sympy vs kernels (docs/verification.md L2.10: 1e-10); both evaluate the same closed form in different
#: orders of operations, so the expected difference is ~1e-14.
SYMPY = 1e-10
#: FE (Hermite cubics, 24 and 48 elements per link, Richardson-extrapolated, error ∝ h⁴)
#: vs the exact clamped-mass modes of a locked single link: FE error measured ≤ 1.3e-9 on the
#: first three modes (clamped-free βl against the classical values), round-off ~1e-9.
FE_EXACT = 1e-8
#: Convergence target of the assumed-modes frequencies against FE (brief: < 1 % at m = 4).
FE_M4 = 1e-2
#: Slack for "Ritz upper bound" and "error non-increasing in m": the FE reference error.
FE_MONOTONE = 1e-8

# --- interop -------------------------------------------------------------------------------
#: Poles of the undamped linearisation vs ±j2πf: eig of a 2N x 2N real matrix, round-off.
POLES = 1e-8
#: The 2n poles at 0 form n 2x2 Jordan blocks; round-off ε‖A‖ splits each by ~sqrt(ε‖A‖),
#: so allow 1e3 sqrt(EPS) ω_max.
ZERO_POLE_FACTOR = 1e3
