"""The QP solvers behind the MPC: one backend per library, and an exact reference solution.

Every backend solves the QP of :mod:`maglab.control.mpc_qp` (``min 1/2 w' H w + q' w``,
``l <= A w <= u``; the matrices fixed at setup, the vectors new at every step) and returns
the solution in that QP's own layout ``w = [U, s]`` (condensed) or ``[X, U, s]`` (sparse):

``"daqp"`` (default; condensed form only)
    DAQP's dual active-set method (Arnström, Bemporad & Axehill, IEEE TAC 2022) on the
    condensed QP with the slacks eliminated: the moves ``U`` are the variables, their bounds
    DAQP's simple bounds, and every soft state row ``x_min - x_s <= x_k <= x_max - x_s`` a
    DAQP *soft* constraint whose slack costs ``s^2 / (2 rho) + w s``, which is the slack cost
    ``c_quad s^2 + c_lin s`` of :mod:`maglab.control.mpc_qp` for ``rho = 1 / (2 c_quad)``,
    ``w = c_lin`` (the lower and the upper side of a row cannot both be violated, so one
    slack per row and step is the same as one per side). The problem is the same QP; the
    slacks of the result are ``s = max(0, x_min - x_k, x_k - x_max)``. An active-set method
    stops at the exact solution of its final active set; the result is then *polished* on
    that active set (:func:`maglab.control.mpc_step._polish_kernel`): the moves at an active
    bound are set to the bound itself and the others solved from the reduced KKT system, so
    the returned moves satisfy
    their bounds exactly (DAQP's own primal iterate can sit 1e-16..1e-10 outside them).
    Warm start: DAQP keeps the previous working set; a cold solve starts from the empty one.
``"osqp"``
    OSQP (ADMM) on the QP as built, either form, tuned for accuracy: ``eps_abs = 1e-6``,
    ``eps_rel = 0``, solution polishing, adaptive ``rho``, warm start from the previous primal
    and dual solution.
``"proxsuite"``
    ProxQP's dense backend (proximal augmented Lagrangian), either form: the single-entry
    rows (input bounds, ``s >= 0``) as its box constraints, rows with ``l == u`` as equalities,
    ``eps_abs = 1e-9``; warm start from the previous result.

Each backend's settings are overridden by ``solver_settings`` (its own library's keywords).

A QP whose Hessian changes from one solve to the next (the RTI step of the nonlinear MPC,
:mod:`maglab.control.nonlinear.nmpc`) is set up once from :func:`dense_box_qp` (a dense
Hessian pattern, the variables' bounds the only rows) and given its new Hessian by every
backend's ``update_hessian(H)`` before the ``solve``: DAQP refactors it in its next update,
OSQP takes the new values of its fixed upper-triangular pattern (and refactors its KKT
system), ProxQP's dense backend takes the matrix.
``benchmarks/bench_mpc.py`` measures the three on the rig's condensed QPs against
:func:`certified_solution`, the exact reference: an active set found by DAQP on the QP as built
(slacks explicit, every row a general constraint), the KKT system of that active set solved
directly, and the result accepted only if its KKT residuals (primal and dual feasibility,
stationarity) are below ``1e-9``; the QP being strictly convex, the distance to the optimum is
then at most ``|stationarity| / lambda_min(H)``.
"""

from __future__ import annotations

import time

import numpy as np

from maglab.control.mpc_qp import MpcQp
from maglab.control.mpc_step import _polish_kernel, _solution_kernel  # noqa: F401 (DAQP's result)
from maglab.errors import DesignError, ParameterError

__all__ = [
    "QP_SOLVERS",
    "DEFAULT_SOLVER",
    "DEFAULT_SOLVER_SETTINGS",
    "make_backend",
    "dense_box_qp",
    "certified_solution",
    "DaqpBackend",
    "OsqpBackend",
    "ProxsuiteBackend",
]

#: The accepted ``solver`` values of :func:`maglab.control.mpc.design_mpc`.
QP_SOLVERS = ("daqp", "osqp", "proxsuite")
#: The fastest of :data:`QP_SOLVERS` that met the accuracy in ``benchmarks/bench_mpc.py``.
DEFAULT_SOLVER = "daqp"

#: Settings per solver unless overridden (``solver_settings``), in each library's keywords.
DEFAULT_SOLVER_SETTINGS = {
    # primal_tol: a bound or soft row counts as satisfied within it (scaled QP units, where a
    # unit is about one cost unit); the default 1e-6 would leave that much unresolved
    "daqp": {"primal_tol": 1e-10, "iter_limit": 2000},
    "osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 0.0, "polishing": True,
             "polish_refine_iter": 3, "adaptive_rho": True, "check_termination": 10,
             "max_iter": 4000},
    "proxsuite": {"eps_abs": 1e-9, "eps_rel": 0.0, "max_iter": 10000},
}

_BIG = 1e30  # |bound| >= _BIG is no bound (OSQP_INFTY and DAQP_INF)


def make_backend(solver: str, qp: MpcQp, settings: dict | None = None, *,
                 warm_start: bool = True):
    """The backend ``solver`` (one of :data:`QP_SOLVERS`) set up for ``qp``.

    ``settings`` override :data:`DEFAULT_SOLVER_SETTINGS` ``[solver]``. Raises
    :class:`~maglab.errors.ParameterError` for an unknown solver, a setting the library
    rejects, or a solver that cannot take the form (``"daqp"`` needs the condensed one).
    """
    if solver not in QP_SOLVERS:
        raise ParameterError(f"unknown solver {solver!r}; allowed: {', '.join(QP_SOLVERS)}")
    merged = dict(DEFAULT_SOLVER_SETTINGS[solver])
    merged.update(settings or {})
    cls = {"daqp": DaqpBackend, "osqp": OsqpBackend, "proxsuite": ProxsuiteBackend}[solver]
    return cls(qp, merged, warm_start=warm_start)


def dense_box_qp(n: int) -> MpcQp:
    """The condensed-form :class:`~maglab.control.mpc_qp.MpcQp` of a dense QP in ``n``
    variables whose only constraints are their bounds, ``l <= w <= u``, and whose Hessian is
    given at every solve (``update_hessian``): ``n`` moves of one input, no soft rows. Its
    Hessian template ``n I + 1`` is positive definite with every entry structurally nonzero
    (OSQP keeps the pattern of its setup); the vectors are templates (``q = 0``, ``-1 <= w <=
    1``), every solve gives its own."""
    if not (isinstance(n, int) and n >= 1):
        raise ParameterError(f"dense_box_qp: n must be a positive integer, got {n!r}")
    import scipy.sparse as sp

    H = sp.csc_matrix(n * np.eye(n) + 1.0)
    return MpcQp(formulation="condensed", H=H, q0=np.zeros(n), Gq=np.zeros((n, 0)),
                 Acon=sp.identity(n, format="csc"), l0=-np.ones(n), u0=np.ones(n),
                 G=np.zeros((n, 0)), n=0, m=1, N=n, Nc=n, ns=0,
                 soft_index=np.zeros(0, dtype=np.int64), u_start=0, s_start=n)


def _import(name: str):
    try:
        return __import__(name)
    except ImportError as exc:
        raise ParameterError(
            f"solver {name!r} is not installed ({exc}); pip install {name}"
        ) from None


# ----------------------------------------------------------------------------- DAQP
class DaqpBackend:
    """DAQP on the condensed QP with the slacks as DAQP soft constraints (module docstring).

    ``solve(q, l, u)`` takes the vectors of the QP as built (``w = [U, s]``) and returns
    ``(ok, status, iterations, solve_time [s], w, extra)``; ``extra`` has DAQP's ``exitflag``
    and whether the polish was applied (``polished``).
    """

    name = "daqp"

    def __init__(self, qp: MpcQp, settings: dict, *, warm_start: bool = True):
        if qp.formulation != "condensed":
            raise ParameterError(
                "solver 'daqp' solves the condensed QP; use formulation='condensed' or "
                "solver='osqp' / 'proxsuite'"
            )
        _import("daqp")
        self.settings = dict(settings)
        self.warm_start = bool(warm_start)
        nu, nsl = qp.Nc * qp.m, qp.N * qp.ns
        self._nu, self._nsl = nu, nsl
        H = qp.H.toarray()
        A = qp.Acon.toarray()
        self._H = np.ascontiguousarray(H[:nu, :nu])
        # soft rows x_k (predicted, in U); the upper rows (nu + nsl ..) are the same rows
        self._As = np.ascontiguousarray(A[nu:nu + nsl, :nu])
        self._c_lin = np.asarray(qp.q0[nu:], dtype=float).copy()
        self._c_quad = 0.5 * np.diag(H)[nu:].copy()
        if nsl and not (np.all(self._c_quad > 0) and np.all(self._c_lin >= 0)):
            raise ParameterError("solver 'daqp': the slack costs must be positive")
        self._sense_cold = np.zeros(nu + nsl, dtype=np.int32)
        self._sense_cold[nu:] = 8  # DAQP: soft constraint
        self._setup()
        self._f = np.array(qp.q0[:nu], dtype=float)
        self._cold = True
        self._new_H = False

    def _setup(self) -> None:
        """DAQP's workspace for the matrices (at construction and after unpickling: a
        ``daqp.Model`` does not pickle, so a design sent to another process or deep-copied
        sets its solver up again, from a cold start)."""
        import daqp

        nu, nsl = self._nu, self._nsl
        self._model = daqp.Model()
        zeros = np.zeros(nu + nsl)
        flag, _ = self._model.setup(self._H, np.zeros(nu), self._As, zeros + 1.0, zeros - 1.0,
                                    self._sense_cold)
        if flag < 0:
            raise DesignError(f"solver 'daqp': setup failed (exitflag {flag}); the condensed "
                              "Hessian is not positive definite")
        if nsl:
            rho = np.concatenate([np.ones(nu), 1.0 / (2.0 * self._c_quad)])
            w = np.concatenate([np.zeros(nu), self._c_lin])
            self._model.soft_weights(rho_l=rho, rho_u=rho, w_l=w, w_u=w)
        unknown = sorted(set(self.settings) - set(self._model.settings))
        if unknown:
            raise ParameterError(f"solver 'daqp' has no setting {unknown[0]!r}; allowed: "
                                 f"{', '.join(sorted(self._model.settings))}")
        try:
            self._model.settings = self.settings
        except (KeyError, ValueError, TypeError) as exc:
            raise ParameterError(f"solver 'daqp' rejected a setting: {exc}") from None

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        del state["_model"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._setup()
        self._cold, self._new_H = True, True  # the Hessian as it is now

    def reset(self) -> None:
        self.cold_start()

    def cold_start(self) -> None:
        self._cold = True

    def update_hessian(self, H) -> None:
        """The Hessian of the next solves, ``(nu, nu)`` symmetric positive definite (the
        condensed QP without soft rows); DAQP refactors it in the next ``solve``'s update."""
        self._H[...] = H
        self._new_H = True

    def bound_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)``: the rows of the QP's ``l`` and ``u`` (as built) that make DAQP's
        lower and upper bounds, ``nu + nsl`` each (the moves' bounds, then one side of each
        soft row): :meth:`solve` takes ``bl = l[lower]``, ``bu = u[upper]``."""
        nu, nsl = self._nu, self._nsl
        lower = np.concatenate([np.arange(nu), nu + np.arange(nsl)])
        upper = np.concatenate([np.arange(nu), nu + nsl + np.arange(nsl)])
        return lower, upper

    def solve_bounds(self, f, bl, bu):
        """DAQP on the linear cost ``f`` ``(nu,)`` and its own bounds ``bl``, ``bu``
        ``(nu + nsl,)`` (contiguous float64, :meth:`bound_rows`; DAQP keeps pointers to them
        until the next call): ``(exitflag, info)`` of DAQP (``x``, ``lam`` in ``info``);
        warm-started from the last working set unless the last solve failed."""
        new = {"H": self._H} if self._new_H else {}
        self._new_H = False
        if self._cold or not self.warm_start:
            self._model.update(f=f, bupper=bu, blower=bl, sense=self._sense_cold, **new)
        else:
            self._model.update(f=f, bupper=bu, blower=bl, **new)  # keeps the last working set
        x, _, flag, info = self._model.solve()
        self._cold = flag not in (1, 2)  # 1 optimal, 2 optimal with soft constraints violated
        info["x"] = x
        return flag, info

    def solve(self, q, l, u):
        nu, nsl = self._nu, self._nsl
        f = self._f if q is None else q[:nu]
        if nsl:
            bu = np.concatenate([u[:nu], u[nu + nsl:nu + 2 * nsl]])
            bl = np.concatenate([l[:nu], l[nu:nu + nsl]])
        else:
            bu, bl = np.ascontiguousarray(u, dtype=float), np.ascontiguousarray(l, dtype=float)
        flag, info = self.solve_bounds(np.ascontiguousarray(f, dtype=float), bl, bu)
        x = info["x"]
        it, st = int(info["iterations"]), float(info["solve_time"])
        if flag not in (1, 2):
            return False, f"daqp exitflag {flag}", it, st, None, {"exitflag": int(flag)}
        w = np.empty(nu + nsl)
        code = _solution_kernel(self._H, f, self._As, bl, bu, self._c_lin, self._c_quad, x,
                                info["lam"], w)
        return True, "solved", it, st, w, {"exitflag": int(flag), "polished": code == 1}


# ----------------------------------------------------------------------------- OSQP
class _SetUpAgain:
    """Pickling by construction: a copy is the backend set up again from its QP, settings and
    warm-start flag (the solver libraries' objects do not pickle), from a cold start; a
    Hessian given by ``update_hessian`` is not carried over (the next one is)."""

    def __reduce__(self):
        return (_set_up_again, (type(self), self._built_from))


def _set_up_again(cls, built_from):
    qp, settings, warm_start = built_from
    return cls(qp, settings, warm_start=warm_start)


class OsqpBackend(_SetUpAgain):
    """OSQP on the QP as built (either form); module docstring for the settings."""

    name = "osqp"

    def __init__(self, qp: MpcQp, settings: dict, *, warm_start: bool = True):
        self._built_from = (qp, dict(settings), warm_start)
        osqp = _import("osqp")
        self.settings = dict(settings)
        self.settings.setdefault("warm_starting", bool(warm_start))
        self.warm_start = bool(self.settings["warm_starting"])
        self._n, self._m = qp.n_variables, qp.n_constraints
        self._solver = osqp.OSQP()
        try:
            self._solver.setup(qp.H, np.array(qp.q0), qp.Acon, np.maximum(qp.l0, -_BIG),
                               np.minimum(qp.u0, _BIG), **self.settings)
        except (ValueError, TypeError, osqp.OSQPException) as exc:
            raise ParameterError(f"solver 'osqp' rejected the problem or a setting: {exc}"
                                 ) from None
        self._calls = _OsqpCalls(self._solver)
        self._solved = int(osqp.SolverStatus.OSQP_SOLVED)
        self._rho0 = float(self.settings.get("rho", 0.1))
        # the upper-triangular pattern OSQP keeps of the Hessian (CSC order): update_hessian
        import scipy.sparse as sp

        Pu = sp.triu(qp.H, format="csc")
        Pu.sort_indices()
        self._P_rows = Pu.indices.astype(np.int64)
        self._P_cols = np.repeat(np.arange(Pu.shape[1]), np.diff(Pu.indptr))

    def reset(self) -> None:
        """Back to the initial step size ``rho`` and a cold start (runs after a reset are
        identical)."""
        self._solver.update_settings(rho=self._rho0)
        self.cold_start()

    def cold_start(self) -> None:
        self._solver.warm_start(x=np.zeros(self._n), y=np.zeros(self._m))

    def update_hessian(self, H) -> None:
        """New Hessian values ``H (nw, nw)`` (symmetric) on the pattern of the setup's: its
        upper triangle there; an entry outside the pattern is not representable."""
        self._calls.update_hessian(np.ascontiguousarray(
            np.asarray(H, dtype=float)[self._P_rows, self._P_cols]))

    def solve(self, q, l, u):
        status_val, status, it, st, obj, rho_up, x = self._calls.solve(q, l, u)
        extra = {"status_val": status_val, "objective": obj, "rho_updates": rho_up}
        if status_val != self._solved or not np.all(np.isfinite(x)):
            if not np.all(np.isfinite(x)):
                self.cold_start()  # do not warm-start the next solve from garbage
            return False, status, it, st, None, extra
        return True, status, it, st, x, extra


class _OsqpCalls:
    """The two OSQP calls of a step: new vectors, then solve.

    ``osqp.OSQP.update`` and ``.solve`` (1.x) wrap the extension's solver object and, on every
    call, re-clip the bounds and copy all of ``info`` into a new namespace, about 14 us of a
    ~50 us step on the benchmark problem. When the wrapper exposes that solver object (its
    ``_solver`` attribute in osqp 1.0-1.1) with the methods used here, they are called
    directly, with the same arguments the wrapper would pass (the bounds are already clipped
    to ``OSQP_INFTY`` by the caller); otherwise the public API is used. Both give the same
    iterates (tested).
    """

    def __init__(self, solver, *, direct: bool = True):
        self._public = solver
        ext = getattr(solver, "_solver", None)
        needed = ("update_data_vec", "solve", "info", "solution")
        self._ext = ext if direct and all(hasattr(ext, a) for a in needed) else None

    @property
    def direct(self) -> bool:
        return self._ext is not None

    def update_hessian(self, Px) -> None:
        """New values ``Px`` of the Hessian's upper-triangular pattern (CSC order)."""
        if self._ext is not None and hasattr(self._ext, "update_data_mat"):
            self._ext.update_data_mat(P_x=Px, P_i=None, A_x=None, A_i=None)
        else:
            self._public.update(Px=Px)

    def solve(self, q, l, u):
        """``(status_val, status, iterations, solve_time, objective, rho_updates, x)`` for the
        linear cost ``q`` (``None``: unchanged) and the bounds ``l, u``."""
        if self._ext is not None:
            ext = self._ext
            ext.update_data_vec(q=q, l=l, u=u)
            ext.solve()
            info = ext.info
            x = ext.solution.x
        else:
            if q is None:
                self._public.update(l=l, u=u)
            else:
                self._public.update(q=q, l=l, u=u)
            res = self._public.solve(raise_error=False)
            info, x = res.info, res.x
        return (int(info.status_val), str(info.status), int(info.iter), float(info.solve_time),
                float(info.obj_val), int(info.rho_updates), x)


# ----------------------------------------------------------------------------- ProxQP
class ProxsuiteBackend(_SetUpAgain):
    """ProxQP (dense backend) on the QP as built (either form); module docstring."""

    name = "proxsuite"

    def __init__(self, qp: MpcQp, settings: dict, *, warm_start: bool = True):
        self._built_from = (qp, dict(settings), warm_start)
        _import("proxsuite")
        from proxsuite import proxqp

        self._proxqp = proxqp
        self.settings = dict(settings)
        self.warm_start = bool(warm_start)
        H, A = qp.H.toarray(), qp.Acon.toarray()
        n = H.shape[0]
        nnz = A != 0.0
        single = (nnz.sum(axis=1) == 1) & (np.abs(A).sum(axis=1) == 1.0) & (A.sum(axis=1) > 0)
        eq = np.asarray(qp.l0 == qp.u0)
        box = single & ~eq
        var = np.argmax(nnz, axis=1)
        # one box row per variable at most (else they stay general rows)
        counts = np.bincount(var[box], minlength=n)
        box &= counts[var] == 1
        self._eq, self._box = np.flatnonzero(eq), np.flatnonzero(box)
        self._in = np.flatnonzero(~eq & ~box)
        self._box_var = var[self._box]
        self._n = n
        self._solver = proxqp.dense.QP(n, self._eq.size, self._in.size, True)
        st = self._solver.settings
        st.verbose = False
        for key, value in self.settings.items():
            if not hasattr(st, key):
                raise ParameterError(f"solver 'proxsuite' has no setting {key!r}")
            setattr(st, key, value)
        self._H, self._Aeq, self._Ain = H, A[self._eq], A[self._in]
        self._initialized = False
        self._cold = True
        self._new_H = False

    def reset(self) -> None:
        self.cold_start()

    def update_hessian(self, H) -> None:
        """The Hessian of the next solves, ``(nw, nw)`` symmetric (given to ProxQP with the
        next solve's vectors)."""
        self._H = np.array(H, dtype=float)
        self._new_H = True

    def cold_start(self) -> None:
        self._cold = True

    def _vectors(self, l, u):
        big = 1e20  # ProxQP's "no bound"
        lb = np.full(self._n, -big)
        ub = np.full(self._n, big)
        lb[self._box_var] = np.maximum(l[self._box], -big)
        ub[self._box_var] = np.minimum(u[self._box], big)
        return (l[self._eq], np.maximum(l[self._in], -big), np.minimum(u[self._in], big), lb,
                ub)

    def solve(self, q, l, u):
        proxqp = self._proxqp
        b, lin, uin, lb, ub = self._vectors(l, u)
        s = self._solver
        cold = self._cold or not self.warm_start
        s.settings.initial_guess = (proxqp.InitialGuess.NO_INITIAL_GUESS if cold else
                                    proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT)
        t0 = time.perf_counter()
        if not self._initialized:
            s.init(self._H, q, self._Aeq if self._eq.size else None, b if self._eq.size else None,
                   self._Ain, lin, uin, lb, ub)
            self._initialized = True
        else:
            s.update(H=self._H if self._new_H else None, g=q, b=b if self._eq.size else None,
                     l=lin, u=uin, l_box=lb, u_box=ub)
        self._new_H = False
        s.solve()
        st = time.perf_counter() - t0
        info = s.results.info
        ok = info.status == proxqp.QPSolverOutput.PROXQP_SOLVED
        x = np.array(s.results.x)
        if not ok or not np.all(np.isfinite(x)):
            self._cold = True
            return False, str(info.status), int(info.iter), st, None, {}
        self._cold = False
        return True, "solved", int(info.iter), st, x, {}


# ----------------------------------------------------------------------------- reference
def certified_solution(H, q, A, l, u, *, tol: float = 1e-9):
    """The exact solution of ``min 1/2 w'Hw + q'w, l <= A w <= u`` (``H`` positive
    definite), certified by its KKT conditions.

    Method: DAQP (every row a general constraint) gives an active set; the KKT system of that
    active set, ``[H A_W'; A_W 0] [w; y] = [-q; b_W]``, is solved directly (NumPy); the result
    is accepted when every row holds within ``tol`` (primal feasibility, relative to the
    bound's size), every multiplier has the sign of its side (dual feasibility, within ``tol``
    times the largest multiplier), and stationarity ``|H w + q + A_W' y|`` is below ``tol``
    (relative to ``|q|``). For a strictly convex QP the distance to the optimum is then at
    most ``|H w + q + A_W' y| / lambda_min(H)`` (the returned ``error_bound``).

    Parameters
    ----------
    H : array_like, shape (n, n)
    q : array_like, shape (n,)
    A : array_like, shape (m, n)
    l, u : array_like, shape (m,)
        ``+-inf`` (or ``|.| >= 1e30``) for no bound.

    Returns
    -------
    w : np.ndarray, shape (n,)
    report : dict
        ``primal_violation``, ``dual_violation``, ``stationarity``, ``error_bound``,
        ``active`` (number of active rows), ``iterations`` (DAQP's).

    Raises
    ------
    DesignError
        When the KKT conditions are not met (no certificate).
    """
    daqp = _import("daqp")
    H = np.asarray(H, dtype=float)
    A = np.asarray(A, dtype=float)
    q, l, u = (np.asarray(v, dtype=float) for v in (q, l, u))
    lc, uc = np.maximum(l, -_BIG), np.minimum(u, _BIG)
    x, _, flag, info = daqp.solve(H, q, A, uc, lc, primal_tol=1e-12, iter_limit=100000)
    if flag < 1:
        raise DesignError(f"certified_solution: DAQP found no solution (exitflag {flag})")
    lam = np.asarray(info["lam"])
    W = np.flatnonzero(lam != 0.0)
    upper = lam[W] > 0
    scale = np.maximum(1.0, np.maximum(np.where(np.abs(lc) < _BIG, np.abs(lc), 0.0),
                                       np.where(np.abs(uc) < _BIG, np.abs(uc), 0.0)))
    qn = max(1.0, float(np.linalg.norm(q)))
    for _ in range(20):  # DAQP's active set, corrected by any row the exact solve violates
        w, y = _equality_qp(H, q, A[W], np.where(upper, uc[W], lc[W]))
        Aw = A @ w
        lo_v, hi_v = (lc - Aw) / scale, (Aw - uc) / scale
        lo_v[W], hi_v[W] = 0.0, 0.0
        worst = int(np.argmax(np.maximum(lo_v, hi_v)))
        if max(lo_v[worst], hi_v[worst]) <= tol:
            break
        W = np.append(W, worst)
        upper = np.append(upper, hi_v[worst] > lo_v[worst])
    primal = float(max(0.0, np.max((lc - Aw) / scale), np.max((Aw - uc) / scale)))
    ymax = max(1.0, float(np.max(np.abs(y), initial=0.0)))
    wrong = np.where(upper, -y, y)  # an upper row needs y >= 0, a lower one y <= 0
    dual = float(np.max(wrong, initial=0.0)) / ymax
    r = H @ w + q + A[W].T @ y
    stat = float(np.linalg.norm(r)) / qn
    lmin = float(np.linalg.eigvalsh(H)[0])
    report = {"primal_violation": primal, "dual_violation": dual, "stationarity": stat,
              "error_bound": float(np.linalg.norm(r)) / lmin, "active": int(W.size),
              "iterations": int(info["iterations"])}
    if not (primal <= tol and dual <= tol and stat <= tol):
        raise DesignError(f"certified_solution: the KKT conditions do not hold ({report})")
    return w, report


def _equality_qp(H, q, Aw, bw):
    """``(w, y)`` of ``min 1/2 w'Hw + q'w, Aw w = bw`` by the null-space method (SVD of
    ``Aw``), multipliers by least squares on ``H w + q + Aw' y = 0``."""
    if Aw.shape[0] == 0:
        w = np.linalg.solve(H, -q)
        return w, np.zeros(0)
    U, sv, Vt = np.linalg.svd(Aw)
    rank = int(np.sum(sv > sv[0] * 1e-13))
    # particular solution on the row space, then the best point of the null space
    wp = Vt[:rank].T @ ((U[:, :rank].T @ bw) / sv[:rank])
    Z = Vt[rank:].T
    w = wp
    if Z.shape[1]:
        Hz = Z.T @ H @ Z
        w = wp + Z @ np.linalg.solve(Hz, -(Z.T @ (H @ wp + q)))
        w = w + Z @ np.linalg.solve(Hz, -(Z.T @ (H @ w + q)))  # one refinement step
    def lsq(g):  # least-squares y of Aw' y = -g
        return -(U[:, :rank] @ ((Vt[:rank] @ g) / sv[:rank]))

    y = lsq(H @ w + q)
    for _ in range(2):  # iterative refinement of the multipliers
        y = y + lsq(H @ w + q + Aw.T @ y)
    return w, y
