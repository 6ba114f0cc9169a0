"""A single-precision realization of a :class:`~maglab.linear.forms.ControllerForm`: the same
law in coordinates that split its undamped modes off, for the ``--float32`` export.

Why: a polynomial controller's form (RST's observable canonical form of ``1 / A0``) keeps
partial sums of ``S y`` and ``T w`` in its states, terms ~250x (RST) to ~9e3x (sinusoidal
RST) the command they sum to, and its unsaturated dynamics ``A = Ac + Bs Cc`` (the companion
of ``R``) holds the undamped modes of the disturbance model (an integrator, a resonator at
``w Ts = 0.0063`` rad). In float32 each sample's rounding of those large states excites the
undamped modes, which in a replay keep every error: 1.6e-3 (RST) and 0.59 (sinusoidal RST)
of the command range off maglab's double runtime (measured on the conformance runs).

The cure, one similarity transform ``xc = V z`` computed here from the form itself
(:meth:`ControllerForm.unsaturated`):

- ``V``: the real Schur vectors of ``A`` ordered undamped first (``|lambda| >= 1 -``
  :data:`UNDAMPED`), the damped block decoupled from the undamped one by a Sylvester solve
  (``[[I, X], [0, I]]``), each column scaled so that its state is its share of ``v`` (``Cc
  V = 1``). ``L = V^-1 A V`` is block diagonal, each block quasi-triangular: the undamped
  modes form a cascade (an integrator fed by the resonator), not a partial-fraction sum
  (whose residues, ~1/theta^2 for a resonator at theta next to the integrator, cancel);
- the update is written around the unsaturated system, the clip's excess fed back::

      v = u0 + Cc' z + Dc (w - w0),  u = clip(v)
      z+ = L z + B' (w - w0) + Bs' (u - v)

  with ``B' = V^-1 (Bc + Bs Dc)``, ``Bs' = V^-1 Bs``, ``Cc' = Cc V``. This is the form's law
  exactly (``Ac xc + Bc dw + Bs (u - u0) = A xc + B dw + Bs (u - v)`` since ``v - u0 = Cc xc
  + Dc dw``); while nothing clips ``u - v`` is exactly zero, so an integrator stays an
  integrator (``1.0f``) and the damped modes never feed the undamped ones.

Measured (float32 C against maglab's double runtime, max error / command range): on the
conformance runs RST 1.6e-3 -> 7.4e-7, sinusoidal RST 0.59 -> 1.6e-6, integral LQI 4.5e-5
-> 4.9e-6; on a foreign record that saturates the input (the LQI's square-wave run: RST
clipped 3.5 %, sinusoidal RST 67 % of the samples) RST 1.6e-2 -> 5.6e-6, sinusoidal RST
9.4e-3 -> 1.6e-4 (its resonator, 1/theta = 160, keeps what the clip's switching injects).

Used where it pays: a form whose unsaturated dynamics has an undamped mode, where rounding
accumulates; a strictly stable form forgets its rounding and keeps its own coordinates (the
observer-based compensator: 1.4e-5 there, 3.3e-5 in eigenvector coordinates). Not for a form with
conditionally integrated states (``windup``: the rule reads a state's own ``Bc`` increment,
which the transform mixes), nor one whose undamped and damped modes are too close to split
(``cond(V)`` above :data:`MAX_CONDITION`): :func:`modal_form` returns ``None`` there and the
export keeps the form's own coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maglab.linear.forms import ControllerForm

__all__ = ["MAX_CONDITION", "RESIDUAL", "UNDAMPED", "ModalForm", "modal_form"]

#: a mode with ``|lambda| >= 1 - UNDAMPED`` is undamped (the realization is used)
UNDAMPED = 1e-6
#: the largest entry of ``V^-1 A V`` off the Schur blocks' pattern accepted (relative to
#: ``|A| cond(V)``): what is there is rounding, dropped
RESIDUAL = 1e-12
#: the largest condition number of ``V`` accepted: the conversion then costs at most ~1e-8
#: relative in double (below float32's 6e-8). The sinusoidal RST: 5.9e4, RST 3.1e2.
MAX_CONDITION = 1e8


@dataclass(frozen=True)
class ModalForm:
    """``L (nc, nc)`` block diagonal (the first ``n_undamped`` states undamped), ``B (nc,
    nw)``, ``Bs (nc, m)``, ``Cc (m, nc)``, ``Fc (nc, nw)``, ``xc0 (nc,)``, the transform ``V
    (nc, nc)`` (``xc = V z``) and the eigenvalues ``poles (nc,)`` of ``A`` (complex);
    ``Dc``, offsets and bounds are the form's."""

    L: np.ndarray
    B: np.ndarray
    Bs: np.ndarray
    Cc: np.ndarray
    Fc: np.ndarray
    xc0: np.ndarray
    V: np.ndarray
    poles: np.ndarray
    n_undamped: int


def modal_form(form: ControllerForm) -> ModalForm | None:
    """The realization of ``form`` of the module docstring, or ``None`` when it does not
    apply (no states, conditionally integrated states, no undamped mode, undamped and damped
    modes too close to split: ``cond(V)`` above :data:`MAX_CONDITION`)."""
    import scipy.linalg

    nc = form.n_states
    if nc == 0 or bool(np.any(form.windup)):
        return None
    A, B, C, _ = form.unsaturated()
    lam = np.linalg.eigvals(A)
    if not np.any(np.abs(lam) >= 1.0 - UNDAMPED):
        return None
    S, Z, k = scipy.linalg.schur(A, output="real",
                                 sort=lambda re, im: np.hypot(re, im) >= 1.0 - UNDAMPED)
    V = Z.copy()
    if k < nc:  # decouple: [[I, X], [0, I]] with S11 X - X S22 = -S12
        X = scipy.linalg.solve_sylvester(S[:k, :k], -S[k:, k:], -S[:k, k:])
        V[:, k:] = Z[:, k:] + Z[:, :k] @ X
    c = C[0]
    for i in range(nc):  # each state its share of v where the state reaches v
        g = float(c @ V[:, i])
        if abs(g) > 1e-6 * np.linalg.norm(c) * np.linalg.norm(V[:, i]):
            V[:, i] /= g
    if not np.all(np.isfinite(V)) or np.linalg.cond(V) > MAX_CONDITION:
        return None
    Vi = np.linalg.inv(V)
    L = Vi @ A @ V
    keep = np.zeros((nc, nc), dtype=bool)  # the Schur blocks' pattern: the rest is rounding
    keep[:k, :k] = S[:k, :k] != 0.0
    keep[k:, k:] = S[k:, k:] != 0.0
    if np.linalg.norm(np.where(keep, 0.0, L)) > RESIDUAL * max(np.linalg.norm(A), 1e-300) \
            * np.linalg.cond(V):
        return None
    L = np.where(keep, L, 0.0)
    return ModalForm(L=L, B=Vi @ B, Bs=Vi @ form.Bs, Cc=C @ V, Fc=Vi @ form.Fc,
                     xc0=Vi @ form.xc0, V=V, poles=lam, n_undamped=k)
