"""Nonlinear MPC by real-time iteration (RTI) SQP on the plant's own model (issue 19); the
condensed QP of each iteration solved by DAQP (default), OSQP or ProxQP through
:mod:`maglab.control.qp_solvers`.

Prediction model: the plant's ``f`` (its compiled transcription, :mod:`maglab.plants.compiled`)
integrated by ``substeps`` RK4 steps over each period ``Ts``, ``x[k+1] = F(x[k], u[k])``,
augmented with the integral of the position error ``xi[k+1] = xi[k] + Ts (p[k] - rf)`` (integral
action: offset-free under a constant model error). Cost over the horizon ``N``::

    sum_{k<N} (X[k] - Xr)' Q (X[k] - Xr) + R (u[k] - ur)^2 + (X[N] - Xr)' P (X[N] - Xr)

with ``X = (x, xi)``, ``(Xr, ur)`` the equilibrium at the planned reference ``rf`` (the
trajectory of :class:`~maglab.control.nonlinear.shaper.ReferenceShaper`, held over the
horizon) and ``P`` the discrete Riccati solution of the linearization at the design point. The
input is bounded by the plant's ``input_bounds``; the states are not constrained (a hard
position bound can make the QP infeasible once the ball is off course).

Real-time iteration (Diehl et al.): one SQP step per sample. The previous solution shifted by
one sample is the linearization trajectory ``(xb, ub)``; multiple shooting gives the QP in the
deviations ``(dx[0..N], du[0..N-1])``::

    dx[0] = x0 - xb[0],     dx[k+1] = A_k dx[k] + B_k du[k] + d_k,   d_k = F(xb[k], ub[k]) - xb[k+1]
    u_min - ub[k] <= du[k] <= u_max - ub[k]

``A_k, B_k`` are the RK4 step's exact sensitivities (chain rule through the stages with the
plant's analytic ``df/dx``; ``df/du`` by a difference of ``f``, which is affine in ``u``).

Condensing (the state deviations eliminated, ``dx[k] = w_k + sum_{j<k} G_kj du[j]`` with the
free response ``w``) leaves a dense QP in the ``N`` input moves with box constraints, built in
``O(N^2 n^2)`` by backward recursions instead of forming the ``G_kj``::

    S_N = P,  S_k = Q + A_k' S_{k+1} A_k              (cost-to-go of a state deviation)
    H_jj = B_j' S_{j+1} B_j + R,  H_ij = B_i' A_{i+1}' ... A_j' S_{j+1} B_j   (i < j)
    lam_N = P e_N,  lam_k = Q e_k + A_k' lam_{k+1},   g_i = B_i' lam_{i+1} + R (ub_i - ur)

(``e_k = xb_k + w_k - Xr`` the free-response error). Linearization, condensing, the new plan
and its shift are two compiled kernels with preallocated buffers (:func:`rti_qp`,
:func:`rti_update`); what is left in Python is the reference planner and one QP solve.

QP solver (``solver=``, :data:`~maglab.control.qp_solvers.QP_SOLVERS`): the QP changes in its
Hessian at every sample, so every backend is set up once on the pattern of
:func:`~maglab.control.qp_solvers.dense_box_qp` and given the new Hessian by
``update_hessian``. DAQP (the default), a dual active-set method for small dense QPs, solves a
box-constrained QP of 20 moves exactly in a few microseconds from the previous working set;
OSQP (ADMM) with the settings :data:`SOLVER_SETTINGS` ``["osqp"]`` (those of the first
implementation, which solved this QP with OSQP alone) refactors its KKT system at every sample
and stops at ``1e-5``; ProxQP's dense backend is the third choice. A QP the solver does not
solve leaves the shifted plan of the previous sample in force (``last_info["qp_status"]``).

Why a hand-built RTI on these solvers rather than CasADi: the QP of one RTI step is small and
dense and changes only in its values, the case an active-set solver warm-started from the
previous working set is built for (microseconds); the solvers are already maglab's (the linear
MPC), while CasADi would add a large dependency whose Python call overhead per solve is itself
of the order of the 500 us budget, and its symbolic model would be a second copy of the plant
equations instead of the plant's own ``f``.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg
from numba import njit

import maglab._numba_cache  # noqa: F401
from maglab.control.nonlinear.shaper import ReferenceShaper
from maglab.control.qp_solvers import DEFAULT_SOLVER, QP_SOLVERS, dense_box_qp, make_backend
from maglab.errors import DesignError, ParameterError
from maglab.plants import compiled as _k
from maglab.plants.kernel_api import lane_jacobian

__all__ = ["NonlinearMPC", "nmpc", "rk4_sensitivities", "rti_qp", "rti_update",
           "SOLVER_SETTINGS"]

#: The NMPC's settings per QP solver unless overridden (``solver_settings``), merged over
#: :data:`maglab.control.qp_solvers.DEFAULT_SOLVER_SETTINGS`. OSQP's are those of the first
#: implementation: a fixed adaptive-rho interval (the default one depends on the setup time,
#: which makes runs non-deterministic), ``1e-5`` tolerances, no polish.
SOLVER_SETTINGS = {
    "daqp": {},
    "osqp": {"verbose": False, "eps_abs": 1e-5, "eps_rel": 1e-5, "polishing": False,
             "check_termination": 5, "max_iter": 200, "warm_starting": True,
             "adaptive_rho": True, "adaptive_rho_interval": 25},
    "proxsuite": {"eps_abs": 1e-9, "eps_rel": 0.0, "max_iter": 1000},
}


@njit(cache=True, error_model="numpy")
def _f_into(kind, TH, xs, uu, K, x, u):
    """``K[:, 0] = f(x, u)``: ``xs (n, 1)``, ``uu (1, 1)`` the lane buffers of the kernel."""
    for i in range(x.size):
        xs[i, 0] = x[i]
    uu[0, 0] = u
    # the shared compiled entry point (one lane), called: inlined, the family's right-hand
    # side with its variants took 50 % longer to compile for ~20 % of the sensitivities' time
    _k.rhs_lanes(kind, TH, xs, uu, K)


@njit(cache=True, error_model="numpy")
def rk4_sensitivities(kind, th, X, U, h, substeps, du, Xn, A, B):
    """For each node ``j``: ``Xn[j] = F(X[j], U[j])`` (``substeps`` RK4 steps of ``h``) and its
    sensitivities ``A[j] = dF/dx (n, n)``, ``B[j] = dF/du (n,)``, by the chain rule through the
    stages: stage ``s`` has ``D_s x = J_s (I + c_s D_{s-1} x)``, ``D_s u = c_s J_s D_{s-1} u +
    b_s`` (``J_s = df/dx``, ``b_s = df/du`` by a difference of step ``du``; ``f`` is affine in
    ``u`` away from the kinks; ``c = 0, h/2, h/2, h``). ``X (N, n)`` (any layout), ``U (N,)``;
    the outputs are written in place. No allocation per node or stage."""
    N, n = X.shape
    TH = np.ascontiguousarray(th).reshape((th.size, 1))
    xs = np.empty((n, 1))
    uu = np.empty((1, 1))
    K0 = np.empty((n, 1))
    K1 = np.empty((n, 1))
    ua = np.empty(1)
    x = np.empty(n)
    xst = np.empty(n)
    kst = np.empty(n)
    ksum = np.empty(n)
    J = np.empty((n, n))
    Dx = np.empty((n, n))
    Du = np.empty(n)
    Dxn = np.empty((n, n))
    Dun = np.empty(n)
    Sx = np.empty((n, n))
    Su = np.empty(n)
    Phi = np.empty((n, n))
    Gam = np.empty(n)
    T = np.empty((n, n))
    t = np.empty(n)
    cs = (0.0, 0.5 * h, 0.5 * h, h)
    ws = (1.0, 2.0, 2.0, 1.0)
    for j in range(N):
        for i in range(n):
            x[i] = X[j, i]
        u = U[j]
        ua[0] = u
        for r in range(n):
            Gam[r] = 0.0
            for c in range(n):
                Phi[r, c] = 1.0 if r == c else 0.0
        for _ in range(substeps):
            for r in range(n):
                ksum[r] = 0.0
                Su[r] = 0.0
                for c in range(n):
                    Sx[r, c] = 0.0
            for s in range(4):
                cst = cs[s]
                for i in range(n):
                    xst[i] = x[i] + cst * kst[i] if s > 0 else x[i]
                _f_into(kind, TH, xs, uu, K0, xst, u)
                _f_into(kind, TH, xs, uu, K1, xst, u + du)
                lane_jacobian(kind, th, xst, ua, J)
                for r in range(n):
                    kst[r] = K0[r, 0]
                    ksum[r] += ws[s] * K0[r, 0]
                    b = (K1[r, 0] - K0[r, 0]) / du
                    if s == 0:
                        for c in range(n):
                            Dxn[r, c] = J[r, c]
                        Dun[r] = b
                    else:
                        acc = 0.0
                        for q in range(n):
                            acc += J[r, q] * Du[q]
                        Dun[r] = cst * acc + b
                        for c in range(n):
                            acc = 0.0
                            for q in range(n):
                                acc += J[r, q] * Dx[q, c]
                            Dxn[r, c] = J[r, c] + cst * acc
                for r in range(n):
                    Du[r] = Dun[r]
                    Su[r] += ws[s] * Dun[r]
                    for c in range(n):
                        Dx[r, c] = Dxn[r, c]
                        Sx[r, c] += ws[s] * Dxn[r, c]
            # the sub-step's sensitivity S = I + h/6 sum w_s D_s, chained onto the node's
            for r in range(n):
                x[r] += h / 6.0 * ksum[r]
                Su[r] *= h / 6.0
                for c in range(n):
                    Sx[r, c] = (1.0 if r == c else 0.0) + h / 6.0 * Sx[r, c]
            for r in range(n):
                acc = Su[r]
                for q in range(n):
                    acc += Sx[r, q] * Gam[q]
                t[r] = acc
                for c in range(n):
                    acc = 0.0
                    for q in range(n):
                        acc += Sx[r, q] * Phi[q, c]
                    T[r, c] = acc
            for r in range(n):
                Gam[r] = t[r]
                for c in range(n):
                    Phi[r, c] = T[r, c]
        for r in range(n):
            Xn[j, r] = x[r]
            B[j, r] = Gam[r]
            for c in range(n):
                A[j, r, c] = Phi[r, c]


@njit(cache=True, error_model="numpy")
def rti_qp(kind, th, xb, ub, X0, rf, first, grid, xops, uops, Q, P, R, Ts, ip, substeps,
           du_fd, su, cs, u_min, u_max, Aa, Ba, d, Xr, H, g, lo, hi):
    """Linearize along the plan and condense (module docstring): one RTI step's QP.

    In: the plan ``xb (N + 1, 4)``, ``ub (N,)`` (filled with the measured state and the
    equilibrium input when ``first``), the augmented measured state ``X0 (4,)``, the planned
    reference ``rf`` [m], the equilibria ``xops (3, G)``, ``uops (G,)`` on the position grid
    ``grid (G,)``, the weights ``Q, P (4, 4)``, ``R``; ``su`` the scale of the moves (``du = su
    z``), ``cs`` the cost scale. Out (in place): the augmented model ``Aa (N, 4, 4)``, ``Ba (N,
    4)``, defects ``d (N, 4)``, the target ``Xr (4,)``, and the QP ``min 1/2 z' H z + g' z``,
    ``lo <= z <= hi``. Returns whether every number of the QP is finite."""
    N = ub.size
    n = 4
    G = grid.size
    s = min(max(rf, grid[0]), grid[G - 1])
    for i in range(3):
        Xr[i] = np.interp(s, grid, xops[i])
    Xr[3] = 0.0
    ur = np.interp(s, grid, uops)
    if first:  # the plan rests at the measured state
        for k in range(N + 1):
            for i in range(n):
                xb[k, i] = X0[i]
        for k in range(N):
            ub[k] = ur
    Xn = np.empty((N, 3))
    A = np.empty((N, 3, 3))
    B = np.empty((N, 3))
    # (a C-contiguous copy: the one specialization the tests and the benchmark call too)
    rk4_sensitivities(kind, th, np.ascontiguousarray(xb[:N, :3]), ub, Ts, substeps, du_fd,
                      Xn, A, B)
    for k in range(N):
        for r in range(n):
            for c in range(n):
                Aa[k, r, c] = 0.0
        for r in range(3):
            for c in range(3):
                Aa[k, r, c] = A[k, r, c]
            Ba[k, r] = B[k, r]
            d[k, r] = Xn[k, r] - xb[k + 1, r]
        Aa[k, 3, ip] = Ts
        Aa[k, 3, 3] = 1.0
        Ba[k, 3] = 0.0
        d[k, 3] = xb[k, 3] + Ts * (xb[k, ip] - rf) - xb[k + 1, 3]
    # free response w and its error e_k = xb_k + w_k - Xr
    e = np.empty((N + 1, n))
    w = np.empty(n)
    wn = np.empty(n)
    for i in range(n):
        w[i] = X0[i] - xb[0, i]
    for k in range(N):
        for r in range(n):
            acc = d[k, r]
            for c in range(n):
                acc += Aa[k, r, c] * w[c]
            wn[r] = acc
        for r in range(n):
            w[r] = wn[r]
            e[k + 1, r] = xb[k + 1, r] + w[r] - Xr[r]
    # backward: S_k (cost-to-go), lam_k (gradient), y_j = S_{j+1} B_j
    S = P.copy()
    Sn = np.empty((n, n))
    AS = np.empty((n, n))
    lam = np.empty(n)
    lamn = np.empty(n)
    for r in range(n):
        acc = 0.0
        for c in range(n):
            acc += P[r, c] * e[N, c]
        lam[r] = acc
    Y = np.empty((N, n))
    for j in range(N - 1, -1, -1):
        # y_j = S_{j+1} B_j, g_j = B_j' lam_{j+1}
        gj = 0.0
        for r in range(n):
            acc = 0.0
            for c in range(n):
                acc += S[r, c] * Ba[j, c]
            Y[j, r] = acc
            gj += Ba[j, r] * lam[r]
        g[j] = gj + R * (ub[j] - ur)
        if j == 0:
            break
        # S_j = Q + A_j' S_{j+1} A_j, lam_j = Q e_j + A_j' lam_{j+1}
        for r in range(n):
            for c in range(n):
                acc = 0.0
                for q in range(n):
                    acc += Aa[j, q, r] * S[q, c]
                AS[r, c] = acc
        for r in range(n):
            acc = 0.0
            for q in range(n):
                acc += Aa[j, q, r] * lam[q] + Q[r, q] * e[j, q]
            lamn[r] = acc
            for c in range(n):
                acc = Q[r, c]
                for q in range(n):
                    acc += AS[r, q] * Aa[j, q, c]
                Sn[r, c] = acc
        for r in range(n):
            lam[r] = lamn[r]
            for c in range(n):
                S[r, c] = Sn[r, c]
    # Hessian: H_jj = B_j' y_j + R, H_ij = B_i' (A_{i+1}' ... A_j' y_j) for i < j
    z = np.empty(n)
    zn = np.empty(n)
    ok = True
    for j in range(N):
        acc = R
        for r in range(n):
            z[r] = Y[j, r]
            acc += Ba[j, r] * z[r]
        H[j, j] = acc * su * su * cs
        for i in range(j - 1, -1, -1):
            for r in range(n):
                a2 = 0.0
                for q in range(n):
                    a2 += Aa[i + 1, q, r] * z[q]
                zn[r] = a2
            acc = 0.0
            for r in range(n):
                z[r] = zn[r]
                acc += Ba[i, r] * z[r]
            H[i, j] = acc * su * su * cs
            H[j, i] = H[i, j]
    for j in range(N):
        g[j] *= su * cs
        lo[j] = (u_min - ub[j]) / su
        hi[j] = (u_max - ub[j]) / su
        if not np.isfinite(g[j]):
            ok = False
        for i in range(N):
            if not np.isfinite(H[i, j]):
                ok = False
    return ok


@njit(cache=True, error_model="numpy")
def rti_update(Aa, Ba, d, xb, ub, X0, z, solved, su, u_min, u_max, out):
    """The new plan and its shift, in place; ``out[0]`` the input to apply now.

    When ``solved`` and the moves ``z (N,)`` are finite: the moves ``du = su z`` give the plan
    ``xb + dx`` of the linearized model (``dx`` rolled out through ``Aa, Ba, d`` from ``dx_0 =
    X0 - xb_0``) and ``ub + du`` clipped to the bounds; otherwise the plan is kept. The input
    is ``ub[0]``; then the plan is shifted by one sample (its last node repeated). Returns
    whether the moves were applied."""
    N = ub.size
    n = 4
    if solved:
        for k in range(N):
            if not np.isfinite(z[k]):
                solved = False
    if solved:
        dx = np.empty(n)
        dxn = np.empty(n)
        for i in range(n):
            dx[i] = X0[i] - xb[0, i]
            xb[0, i] = X0[i]
        for k in range(N):
            duk = su * z[k]
            for r in range(n):
                acc = Ba[k, r] * duk + d[k, r]
                for c in range(n):
                    acc += Aa[k, r, c] * dx[c]
                dxn[r] = acc
            for r in range(n):
                dx[r] = dxn[r]
                xb[k + 1, r] += dx[r]
            ub[k] = min(max(ub[k] + duk, u_min), u_max)
    out[0] = min(max(ub[0], u_min), u_max)
    for k in range(N):
        for i in range(n):
            xb[k, i] = xb[k + 1, i]
    for k in range(N - 1):
        ub[k] = ub[k + 1]
    return solved


def _equilibrium_grid(plant):
    """The equilibria on 399 positions inside the travel (the infeasible ones skipped):
    ``(grid (G,), x (3, G), u (G,))``, memoized per (frozen) plant: shared by its
    controllers, never written."""
    try:
        hit = _GRIDS.get(plant)
    except TypeError:  # an unhashable plant: no memo
        hit = None
    if hit is not None:
        return hit
    from maglab.linear import equilibrium

    p_lo, p_hi = plant.position_bounds
    grid, xs, us = [], [], []
    for p in np.linspace(p_lo, p_hi, 401)[1:-1]:
        try:
            o = equilibrium(plant, position=float(p))
        except Exception:  # noqa: BLE001 - infeasible positions are skipped
            continue
        grid.append(p)
        xs.append(o.x)
        us.append(o.u[0])
    if len(grid) < 2:
        raise DesignError(f"nmpc: {plant.name} has fewer than two feasible equilibria in its "
                          f"travel")
    out = (np.array(grid), np.ascontiguousarray(np.array(xs).T), np.array(us))
    try:
        if len(_GRIDS) >= 16:
            _GRIDS.clear()
        _GRIDS[plant] = out
    except TypeError:
        pass
    return out


_GRIDS: dict = {}


class NonlinearMPC:
    """RTI-SQP nonlinear MPC; see the module docstring. ``needs = "state"``.

    Attributes
    ----------
    horizon : int
    solver : str
        The QP solver, one of :data:`~maglab.control.qp_solvers.QP_SOLVERS`.
    solver_settings : dict
        Its settings (its own library's keywords).
    solve_times : list of float
        Wall time of every ``step`` [s] (linearization, QP update and solve).
    last_info : dict
        ``saturated``, ``qp_status``, ``qp_iterations``, ``reference_planned``.
    """

    method = "nmpc"
    needs = "state"
    n_inputs = 1

    def __init__(self, plant, *, Ts: float, horizon: int = 20, Q, R: float,
                 integral_weight: float, position: float, shaper_bandwidth: float,
                 substeps: int = 1, plan_from_state: bool = True, solver: str = DEFAULT_SOLVER,
                 solver_settings: dict | None = None) -> None:
        from maglab.linear import equilibrium, linearize

        if not (isinstance(Ts, int | float) and np.isfinite(Ts) and Ts > 0):
            raise ParameterError(f"nmpc: Ts must be a positive period [s], got {Ts!r}")
        if not (isinstance(horizon, int) and horizon >= 2):
            raise ParameterError(f"nmpc: horizon must be an integer >= 2, got {horizon!r}")
        if not (isinstance(substeps, int) and substeps >= 1):
            raise ParameterError(f"nmpc: substeps must be an integer >= 1, got {substeps!r}")
        if solver not in QP_SOLVERS:
            raise ParameterError(f"nmpc: unknown solver {solver!r}; allowed: "
                                 f"{', '.join(QP_SOLVERS)}")
        spec = _k.kernel_spec(plant)
        if spec is None or len(plant.states) != 3 or len(plant.inputs) != 1:
            raise DesignError(f"nmpc: needs a built-in single-axis levitator with a compiled "
                              f"model (agh, the single-coil Inteco family, manna); got "
                              f"{plant.name}")
        self.plant, self.Ts, self.horizon, self.substeps = plant, float(Ts), horizon, substeps
        self._kind, self._th = spec
        self.ip = plant.position_index
        self.state_names = tuple(s.name for s in plant.states)
        self.measurement_names = self.state_names
        lo, hi = plant.input_bounds
        self.u_min, self.u_max = np.asarray(lo, float), np.asarray(hi, float)
        self._du = 1e-6 * float(hi[0] - lo[0])
        n = 4
        Qx = np.diag(np.concatenate([np.asarray(Q, float), [float(integral_weight)]]))
        self.Q, self.R = Qx, float(R)
        # terminal weight: Riccati solution of the augmented linearization at the design point
        op = equilibrium(plant, position=position)
        md = linearize(plant, op).discretize(self.Ts)
        Aa = np.block([[md.A, np.zeros((3, 1))], [self.Ts * np.eye(3)[self.ip][None, :],
                                                  np.ones((1, 1))]])
        Ba = np.vstack([md.B, np.zeros((1, 1))])
        self.P = scipy.linalg.solve_discrete_are(Aa, Ba, Qx, np.array([[self.R]]))
        # scaling of the QP: the moves du = su z, the cost by cs (position ~ 1/20 of the
        # travel, the current ~ 1/10 of the design point's)
        p_lo, p_hi = plant.position_bounds
        ps = (p_hi - p_lo) / 20.0
        i0 = float(op.x[plant.current_index])
        scale = np.zeros(n)
        scale[self.ip] = ps
        iv = ({0, 1, 2} - {self.ip, plant.current_index}).pop()
        self.iv = iv
        scale[iv] = 20.0 * ps
        scale[plant.current_index] = 0.1 * max(i0, 1e-3)
        scale[3] = 0.05 * ps
        self._su = 0.1 * float(hi[0] - lo[0])
        self._cost_scale = 1.0 / max(float(np.max(scale**2 * np.diag(Qx))),
                                     self._su**2 * self.R)
        # operating points on a fine grid of the feasible travel
        self._grid, self._xops, self._uops = _equilibrium_grid(plant)
        self.shaper = ReferenceShaper(w=shaper_bandwidth, Ts=self.Ts)
        self.plan_from_state = bool(plan_from_state)
        self.solver = solver
        self.solver_settings = dict(SOLVER_SETTINGS[solver], **(solver_settings or {}))
        # the buffers of the compiled RTI step
        N = horizon
        self._xb = np.zeros((N + 1, n))
        self._ub = np.zeros(N)
        self._X0 = np.zeros(n)
        self._Aa = np.zeros((N, n, n))
        self._Ba = np.zeros((N, n))
        self._d = np.zeros((N, n))
        self._Xr = np.zeros(n)
        self._H = np.zeros((N, N))
        self._g = np.zeros(N)
        self._lo = np.zeros(N)
        self._hi = np.zeros(N)
        self._qp = dense_box_qp(N)
        self.solve_times: list[float] = []
        self.reset()

    # ------------------------------------------------------------------ runtime
    def reset(self) -> None:
        self.shaper.reset()
        self.xi = 0.0
        self._first = True
        self.solve_times = []
        self.last_info = {}
        # a fresh QP workspace: an adapted step size, factorization or working set would
        # otherwise carry over, and runs after a reset would differ in the last digits
        self._backend = make_backend(self.solver, self._qp, self.solver_settings)

    def step(self, measurement, reference: float) -> np.ndarray:
        t0 = time.perf_counter()
        x = np.asarray(measurement, dtype=float)
        if x.shape != (3,):
            raise ParameterError(f"nmpc: step() needs the state estimate "
                                 f"({', '.join(self.state_names)}) of shape (3,), got {x.shape}")
        p = float(x[self.ip])
        if self.plan_from_state and not self.shaper.started:
            rf = self.shaper.step(float(reference), np.array([p, 0.0, 0.0]))[0]
        else:
            rf = self.shaper.step(float(reference))[0]
        X0 = self._X0
        X0[:3] = x
        X0[3] = self.xi
        lo, hi = self.u_min[0], self.u_max[0]
        finite = rti_qp(self._kind, self._th, self._xb, self._ub, X0, rf, self._first,
                        self._grid, self._xops, self._uops, self.Q, self.P, self.R, self.Ts,
                        self.ip, self.substeps, self._du, self._su, self._cost_scale, lo, hi,
                        self._Aa, self._Ba, self._d, self._Xr, self._H, self._g, self._lo,
                        self._hi)
        self._first = False
        status, iters, w, solved = "skipped: non-finite linearization", 0, None, False
        if finite:
            self._backend.update_hessian(self._H)
            solved, status, iters, _, w, _ = self._backend.solve(self._g, self._lo, self._hi)
        u = np.empty(1)
        applied = rti_update(self._Aa, self._Ba, self._d, self._xb, self._ub, X0,
                             self._g if w is None else w, bool(solved and w is not None),
                             self._su, lo, hi, u)
        if finite and not applied:  # do not warm-start the next solve from this one
            self._backend.cold_start()
            if solved:
                status = "skipped: non-finite solution"
        u0 = float(u[0])
        saturated = u0 <= lo or u0 >= hi
        if not saturated:  # conditional integration
            self.xi += self.Ts * (p - rf)
        self.last_info = {"saturated": bool(saturated), "qp_status": status,
                          "qp_iterations": int(iters), "reference_planned": rf}
        self.solve_times.append(time.perf_counter() - t0)
        return u

    def linear_form(self):
        """``None``: nonlinear (no compiled-loop form)."""
        return None

    def describe(self) -> dict:
        return {"method": self.method, "plant": self.plant.name, "Ts": self.Ts,
                "needs": self.needs, "horizon": self.horizon, "substeps": self.substeps,
                "Q": np.diag(self.Q).tolist(), "R": self.R,
                "solver": f"{self.solver} (RTI-SQP)", "shaper_bandwidth": self.shaper.w}

    def __repr__(self) -> str:
        return (f"NonlinearMPC(Ts={self.Ts:g} s, N={self.horizon}, solver={self.solver!r}, "
                f"plant={self.plant.name!r})")


def nmpc(plant, *, Ts: float, horizon: int = 20, Q, R: float, integral_weight: float,
         position: float, shaper_bandwidth: float, substeps: int = 1,
         plan_from_state: bool = True, solver: str = DEFAULT_SOLVER,
         solver_settings: dict | None = None) -> NonlinearMPC:
    """The RTI nonlinear MPC of ``plant`` (designed around ``position`` for the terminal
    weight); ``solver`` one of :data:`~maglab.control.qp_solvers.QP_SOLVERS`."""
    return NonlinearMPC(plant, Ts=Ts, horizon=horizon, Q=Q, R=R,
                        integral_weight=integral_weight, position=position,
                        shaper_bandwidth=shaper_bandwidth, substeps=substeps,
                        plan_from_state=plan_from_state, solver=solver,
                        solver_settings=solver_settings)
