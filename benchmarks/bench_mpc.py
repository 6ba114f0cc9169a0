"""Benchmark: one linear MPC step, ours (OSQP, vectors updated in place) vs cvxpy+OSQP and do-mpc.

The problem (issue 3): the ``inteco-rig`` linearization at 10 mm, 3 states, Ts = 1 ms,
prediction horizon N = 20 (control horizon 20), Q = diag(25000, 0, 0.16), R = 0.5 (the rig's
LQR weights), input bounds [0, 1] (hard) and position bounds [0, 20] mm (soft), seed 001
Table 7. Every controller runs its own closed loop on the discrete linear model with the same
reference (10 mm, a step to 12 mm at 0.3 s, back to 10 mm at 0.9 s) and the same seeded noise
on velocity and current, and every step is timed (target computation, disturbance estimate,
QP update, solve and extraction: everything between the state and the input).

- ours: :func:`maglab.control.mpc.design_mpc`, both QP forms (condensed is the default).
- cvxpy: the same (sparse) QP in the same scaled variables, in deviations from the target
  like ours, with cvxpy Parameters for the initial state and the shifted bounds (DPP: the
  problem is canonicalized once; ``warm_start=True`` keeps OSQP's factorization and warm
  start), and the same OSQP settings.
- do-mpc: the same model, costs, bounds and soft position bounds (do-mpc's slack cost is
  linear only, ``penalty * eps``), solved by IPOPT through CasADi as do-mpc does.

Run: ``.venv/bin/python benchmarks/bench_mpc.py [--steps 1500] [--skip-dompc]``
"""

from __future__ import annotations

import argparse
import importlib.util
import time
import warnings

import numpy as np

from maglab.control.mpc import DEFAULT_OSQP_SETTINGS, design_mpc, table7_constraints
from maglab.linear import equilibrium, linearize
from maglab.plants import get_plant

Ts = 1e-3
N = 20
Q = np.diag([25000.0, 0.0, 0.16])
R = np.array([[0.5]])
RHO = 1e6  # soft_state_weight
NOISE = np.array([0.0, 1e-4, 1e-3])  # per-step std of the process noise on v [m/s], I1 [A]


def reference(k: int) -> float:
    return 0.012 if 300 <= k < 900 else 0.010


class Problem:
    """The shared data: model, operating point, scaling, target map, bounds (scaled)."""

    def __init__(self):
        plant = get_plant("inteco-rig")
        self.op = equilibrium(plant, z=0.010)
        self.model = linearize(plant, self.op)
        self.bounds = table7_constraints(self.model)
        ref = design_mpc(self.model, Ts=Ts, horizon=N, Q=Q, R=R, **self.bounds)
        self.md = ref.model
        self.A, self.B = np.asarray(self.md.A), np.asarray(self.md.B)
        self.Sx, self.Su = ref.x_scale, ref.u_scale
        self.P = ref.P_terminal
        self.M = ref._M  # target map [x_s; u_s] = M [-d; r - z_op] (deviations from op)
        n = self.A.shape[0]
        Sxi = np.diag(1 / self.Sx)
        # the scaled QP data that every solver gets
        self.Ae = Sxi @ self.A @ np.diag(self.Sx)
        self.Be = Sxi @ self.B @ np.diag(self.Su)
        self.Qe = np.diag(self.Sx) @ Q @ np.diag(self.Sx)
        self.Re = np.diag(self.Su) @ R @ np.diag(self.Su)
        self.Pe = np.diag(self.Sx) @ self.P @ np.diag(self.Sx)
        self.u_lo = (0.0 - self.op.u) / self.Su
        self.u_hi = (1.0 - self.op.u) / self.Su
        self.z_lo = (0.0 - self.op.x[0]) / self.Sx[0]
        self.z_hi = (0.020 - self.op.x[0]) / self.Sx[0]
        self.c_lin = RHO * self.Sx[0]  # rho (s + s^2) with s in metres, per scaled slack
        self.c_quad = RHO * self.Sx[0] ** 2
        self.n = n


class _PeerLoop:
    """What a peer must do besides the solve, the same work as ours: disturbance estimate,
    target, scaling."""

    gain = 0.1

    def __init__(self, pb: Problem):
        self.pb = pb
        self.d = np.zeros(pb.n)
        self.prev = None

    def target(self, x, r):
        pb = self.pb
        dx = x - pb.op.x
        if self.prev is not None:
            e = dx - pb.A @ self.prev[0] - pb.B @ self.prev[1]
            self.d += self.gain * (e - self.d)
        t = pb.M @ np.concatenate([-self.d, [r - pb.op.x[0]]])
        return dx, t[: pb.n], t[pb.n:]

    def finish(self, dx, u):
        self.prev = (dx, u - self.pb.op.u)
        return u


class CvxpyMpc(_PeerLoop):
    """The QP in deviations from the target (as ours), so the parameters enter only the
    constraints and the problem is DPP: canonicalized once, then only re-parametrized."""

    def __init__(self, pb: Problem, settings: dict):
        import cvxpy as cp

        super().__init__(pb)
        n, m = pb.n, 1
        dx = cp.Variable((N + 1, n))
        du = cp.Variable((N, m))
        s = cp.Variable(N, nonneg=True)
        self.dx0 = cp.Parameter(n)
        self.ulo, self.uhi = cp.Parameter(m), cp.Parameter(m)
        self.zlo, self.zhi = cp.Parameter(), cp.Parameter()
        cost = cp.quad_form(dx[N], pb.Pe) + pb.c_lin * cp.sum(s) + pb.c_quad * cp.sum_squares(s)
        cons = [dx[0] == self.dx0]
        for k in range(N):
            cost += cp.quad_form(dx[k], pb.Qe) + cp.quad_form(du[k], pb.Re)
            cons += [dx[k + 1] == pb.Ae @ dx[k] + pb.Be @ du[k],
                     du[k] >= self.ulo, du[k] <= self.uhi,
                     dx[k + 1, 0] + s[k] >= self.zlo, dx[k + 1, 0] - s[k] <= self.zhi]
        self.prob = cp.Problem(cp.Minimize(cost), cons)
        assert self.prob.is_dpp()
        self.du = du
        self.settings = settings
        self.cp = cp

    def step(self, x, r):
        pb = self.pb
        dx, xs, us = self.target(x, r)
        xs_e, us_e = xs / pb.Sx, us / pb.Su
        self.dx0.value = dx / pb.Sx - xs_e
        self.ulo.value = pb.u_lo - us_e
        self.uhi.value = pb.u_hi - us_e
        self.zlo.value = pb.z_lo - xs_e[0]
        self.zhi.value = pb.z_hi - xs_e[0]
        self.prob.solve(solver=self.cp.OSQP, warm_start=True, **self.settings)
        nu = us_e + (self.du.value[0] if self.du.value is not None else 0.0)
        u = np.clip(pb.op.u + nu * pb.Su, 0.0, 1.0)
        return self.finish(dx, u)


class DoMpc(_PeerLoop):
    def __init__(self, pb: Problem):
        import casadi
        import do_mpc

        super().__init__(pb)
        n = pb.n
        model = do_mpc.model.Model("discrete")
        x = model.set_variable("_x", "x", shape=(n, 1))
        u = model.set_variable("_u", "u", shape=(1, 1))
        xs = model.set_variable("_tvp", "xs", shape=(n, 1))
        us = model.set_variable("_tvp", "us", shape=(1, 1))
        model.set_rhs("x", casadi.mtimes(casadi.DM(pb.Ae), x) + casadi.mtimes(casadi.DM(pb.Be), u))
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.set_param(n_horizon=N, t_step=Ts, n_robust=0, store_full_solution=False)
        mpc.settings.store_lagr_multiplier = False
        mpc.settings.supress_ipopt_output()
        ex, eu = x - xs, u - us
        lterm = ex.T @ casadi.DM(pb.Qe) @ ex + eu.T @ casadi.DM(pb.Re) @ eu
        mterm = ex.T @ casadi.DM(pb.Pe) @ ex
        mpc.set_objective(mterm=mterm, lterm=lterm)
        mpc.set_rterm(u=0.0)
        mpc.bounds["lower", "_u", "u"] = pb.u_lo
        mpc.bounds["upper", "_u", "u"] = pb.u_hi
        mpc.set_nl_cons("z_max", x[0], ub=pb.z_hi, soft_constraint=True,
                        penalty_term_cons=pb.c_lin)
        mpc.set_nl_cons("z_min", -x[0], ub=-pb.z_lo, soft_constraint=True,
                        penalty_term_cons=pb.c_lin)
        self.tvp = mpc.get_tvp_template()
        mpc.set_tvp_fun(lambda t: self.tvp)
        mpc.setup()
        mpc.x0 = np.zeros(n)
        mpc.set_initial_guess()
        self.mpc = mpc

    def step(self, x, r):
        pb = self.pb
        dx, xs, us = self.target(x, r)
        self.tvp["_tvp", :, "xs"] = xs / pb.Sx
        self.tvp["_tvp", :, "us"] = us / pb.Su
        nu = np.asarray(self.mpc.make_step((dx / pb.Sx).reshape(-1, 1))).ravel()
        u = np.clip(pb.op.u + nu * pb.Su, 0.0, 1.0)
        return self.finish(dx, u)


def closed_loop(pb: Problem, step, steps: int, seed: int = 0):
    """Run ``steps`` samples; returns (step times [s], inputs (steps,), positions (steps,))."""
    rng = np.random.default_rng(seed)
    x = pb.op.x.copy()
    times, us, zs = [], [], []
    for k in range(steps):
        t0 = time.perf_counter()
        u = step(x, reference(k))
        times.append(time.perf_counter() - t0)
        x = pb.op.x + pb.A @ (x - pb.op.x) + pb.B @ (u - pb.op.u) + NOISE * rng.standard_normal(3)
        us.append(float(u[0]))
        zs.append(float(x[0]))
    return np.array(times), np.array(us), np.array(zs)


def summary(name, times, us, zs, base=None):
    ref = np.array([reference(k) for k in range(len(zs))])
    rms = np.sqrt(np.mean((zs - ref) ** 2)) * 1e3
    line = (f"{name:<22} median {np.median(times) * 1e6:9.1f} us   p90 "
            f"{np.percentile(times, 90) * 1e6:9.1f} us   RMS error {rms:.4f} mm")
    if base is not None:
        line += f"   max |u - u_ours| {np.max(np.abs(us - base)):.1e}"
    print(line)
    return float(np.median(times))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--skip-dompc", action="store_true")
    ap.add_argument("--skip-cvxpy", action="store_true")
    args = ap.parse_args()
    pb = Problem()
    print(f"inteco-rig at 10 mm, Ts = 1 ms, N = {N}, 3 states, bounds on U (hard) and z (soft); "
          f"{args.steps} closed-loop steps each; OSQP settings {DEFAULT_OSQP_SETTINGS}")

    results = {}
    ours = {}
    for form in ("condensed", "sparse"):
        ctrl = design_mpc(pb.model, Ts=Ts, horizon=N, Q=Q, R=R, formulation=form,
                          soft_state_weight=RHO, **pb.bounds)
        closed_loop(pb, ctrl.step, 50)  # warm-up (imports, caches)
        ctrl.reset()
        fallbacks = []

        def step(x, r, ctrl=ctrl, fallbacks=fallbacks):
            u = ctrl.step(x, r)
            fallbacks.append(ctrl.last_info["fallback"])
            return u

        ours[form] = closed_loop(pb, step, args.steps)
        name = f"maglab ({form})"
        results[name] = summary(name, *ours[form],
                                None if form == "condensed" else ours["condensed"][1])
        print(f"{'':<22} fallbacks {sum(fallbacks)}, median of the controller's own "
              f"solve_times {np.median(ctrl.solve_times) * 1e6:.1f} us")
    base_u = ours["condensed"][1]
    ours_t = results["maglab (condensed)"]

    peers = {}
    if not args.skip_cvxpy and importlib.util.find_spec("cvxpy"):
        settings = {k: v for k, v in DEFAULT_OSQP_SETTINGS.items() if k != "verbose"}
        cv = CvxpyMpc(pb, settings)
        closed_loop(pb, cv.step, 20)
        cv = CvxpyMpc(pb, settings)
        t, u, z = closed_loop(pb, cv.step, args.steps)
        peers["cvxpy+OSQP"] = summary("cvxpy+OSQP", t, u, z, base_u)
    elif not args.skip_cvxpy:
        print("cvxpy                  not installed (pip install cvxpy)")
    if not args.skip_dompc and importlib.util.find_spec("do_mpc"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            dm = DoMpc(pb)
            t, u, z = closed_loop(pb, dm.step, args.steps)
        peers["do-mpc (IPOPT)"] = summary("do-mpc (IPOPT)", t, u, z, base_u)
    elif not args.skip_dompc:
        print("do-mpc                 not installed (pip install do-mpc)")

    print()
    print(f"ours (condensed) median {ours_t * 1e6:.1f} us  (target <= 100 us): "
          f"{'PASS' if ours_t <= 100e-6 else 'FAIL'}")
    print(f"sparse / condensed = {results['maglab (sparse)'] / ours_t:.2f}")
    targets = {"cvxpy+OSQP": 10.0, "do-mpc (IPOPT)": 30.0}
    for name, t in peers.items():
        ratio = t / ours_t
        print(f"{name} / ours = {ratio:.1f}x  (target >= {targets[name]:.0f}x): "
              f"{'PASS' if ratio >= targets[name] else 'FAIL'}")


if __name__ == "__main__":
    main()
