"""Reference models and helpers for the physics tests (not collected by pytest).

- :mod:`reference.sympy_model`: an independent symbolic assumed-modes model (no flexarm import);
- :mod:`reference.fe_beam`: a Hermite-cubic finite-element Euler-Bernoulli model of the same arm
  (no flexarm import);
- :mod:`reference.beam_theory`: high-precision Euler-Bernoulli frequency roots (mpmath, no
  flexarm import);
- :mod:`reference.numdiff`: high-order central differences;
- :mod:`reference.quadrature`: composite Gauss-Legendre rules;
- :mod:`reference.arms`: the general (non-degenerate) parameter sets and random states.

``tests/conftest.py`` puts ``tests/`` on ``sys.path`` so tests import ``reference.<module>``.
"""
