"""Per-step cost of the nonlinear controllers (issue 19), in maglab's Python loop.

For every controller on every single-axis plant: the median and 99th percentile of one
``step`` over a recorded closed-loop trajectory (the states and references of a set-point step,
so that the NMPC's QP and the inversions do real work), the best of three repetitions (by
median), with the load average and the p99 of the thread's CPU time next to the wall p99 (the
machine is shared: a wall p99 is mostly other processes' time slices). Peers on the same work:

* the linear LQI of the same rig (``lqi``, one step of the same contract in Python);
* for ``nmpc``: each QP solver (DAQP, the default; OSQP; ProxQP), maglab's linear MPC at the
  same horizon N = 20 (DAQP), and two limits: a hand-written loop of the same RTI step (the two
  compiled kernels and DAQP's own ``update``/``solve``, no controller wrapper: what is left if
  maglab's Python costs nothing) and DAQP's solve of the step's QP alone;
* for the flat laws: the limit is the compiled inversion kernel alone
  (``_invert_compiled``), the only model evaluation of a step.

The nonlinear controllers have no compiled-loop form (``linear_form() is None``): they run in
the Python loop, so there is no compiled figure. Budget: NMPC under 500 us per step at N = 20.
The MagnetoShield has no compiled model and no nonlinear designs: not benchmarked.

    PYTHONPATH=src python benchmarks/bench_controllers.py [--steps 2000] [--plants agh,...]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from maglab.experiments.designs import design_controller, recipe_for
from maglab.experiments.nonlinear_designs import NONLINEAR_CONTROLLER_NAMES
from maglab.plants import get_plant
from maglab.sim import ClosedLoop, simulate
from maglab.sim.references import Step


def _trajectory(plant, steps):
    rec = recipe_for(plant)
    ctrl = design_controller("flatness", plant)
    pos = rec.position
    d = 0.3 * pos if plant.name == "manna" else 2e-3
    tr = simulate(plant, ClosedLoop(controller=ctrl),
                  Step(initial=pos, final=pos + d, t_step=0.05, duration=steps * ctrl.Ts))
    return tr.states, tr.reference


class _Timer:
    """Wall time (``perf_counter``) and this thread's CPU time (``thread_time``) of the
    samples, [s]: the CPU time leaves out the time slices other processes took, which is most
    of a wall p99 on a shared machine."""

    def __init__(self, count):
        self.wall, self.cpu = np.empty(count), np.empty(count)

    def start(self):
        self._w, self._c = time.perf_counter(), time.thread_time()

    def stop(self, k):
        self.wall[k] = time.perf_counter() - self._w
        self.cpu[k] = time.thread_time() - self._c

    def skip(self, first):
        self.wall, self.cpu = self.wall[first:], self.cpu[first:]
        return self


def _best(run, repeat):
    """The repetition of ``run()`` (a :class:`_Timer`) with the lowest median: the load of a
    shared machine comes in bursts, which the other repetitions absorb."""
    runs = [run() for _ in range(repeat)]
    return min(runs, key=lambda t: float(np.median(t.wall)))


def _time_steps(ctrl, X, R, repeat=3):
    def run():
        ctrl.reset()
        t = _Timer(len(X))
        for k, (x, r) in enumerate(zip(X, R, strict=True)):
            t.start()
            ctrl.step(x, r)
            t.stop(k)
        return t.skip(10)  # the first steps build the plan

    return _best(run, repeat)


def _med(t):
    return float(np.median(t.wall))


def _fmt(t):
    return (f"{np.median(t.wall) * 1e6:8.1f} us  (p99 {np.percentile(t.wall, 99) * 1e6:8.1f}, "
            f"CPU p99 {np.percentile(t.cpu, 99) * 1e6:7.1f})")


def _nmpc_limit(ctrl, X, R):
    """The RTI step by hand: the controller's compiled kernels and DAQP's model directly
    (the reference planner, the bounds and the shift as the controller does them)."""
    import daqp

    from maglab.control.nonlinear.nmpc import rti_qp, rti_update

    ctrl.reset()
    N = ctrl.horizon
    model = daqp.Model()
    model.setup(np.eye(N), np.zeros(N), np.zeros((0, N)), np.ones(N), -np.ones(N),
                np.zeros(N, dtype=np.int32))
    model.settings = {"primal_tol": 1e-10, "iter_limit": 2000}
    lo, hi = ctrl.u_min[0], ctrl.u_max[0]
    xb, ub, X0, u = ctrl._xb, ctrl._ub, ctrl._X0, np.empty(1)
    args = (ctrl._grid, ctrl._xops, ctrl._uops, ctrl.Q, ctrl.P, ctrl.R, ctrl.Ts, ctrl.ip,
            ctrl.substeps, ctrl._du, ctrl._su, ctrl._cost_scale, lo, hi, ctrl._Aa, ctrl._Ba,
            ctrl._d, ctrl._Xr, ctrl._H, ctrl._g, ctrl._lo, ctrl._hi)
    times, qp, xi, first = _Timer(len(X)), _Timer(len(X)), 0.0, True
    for k, (x, r) in enumerate(zip(X, R, strict=True)):
        times.start()
        rf = ctrl.shaper.step(float(r), None if not first else np.array([x[ctrl.ip], 0, 0]))[0]
        X0[:3] = x
        X0[3] = xi
        rti_qp(ctrl._kind, ctrl._th, xb, ub, X0, rf, first, *args)
        first = False
        qp.start()
        model.update(H=ctrl._H, f=ctrl._g, bupper=ctrl._hi, blower=ctrl._lo)
        z, _, flag, _ = model.solve()
        qp.stop(k)
        rti_update(ctrl._Aa, ctrl._Ba, ctrl._d, xb, ub, X0, z, flag > 0, ctrl._su, lo, hi, u)
        if lo < u[0] < hi:
            xi += ctrl.Ts * (x[ctrl.ip] - rf)
        times.stop(k)
    return times.skip(10), qp.skip(10)


def _bench_nmpc(plant, X, R, base):
    from maglab.control import design_mpc
    from maglab.control.qp_solvers import QP_SOLVERS
    from maglab.experiments.nonlinear_designs import design_nonlinear
    from maglab.linear import equilibrium, linearize

    rows = {}
    for solver in QP_SOLVERS:
        ctrl = design_nonlinear("nmpc", plant, solver=solver)
        t = _time_steps(ctrl, X, R)  # (the first repetition warms the solver library)
        rows[solver] = t
        print(f"  {'nmpc ' + solver:24s} {_fmt(t)}   x{_med(t) / _med(base):5.1f} of lqi")
    ctrl = design_nonlinear("nmpc", plant)
    pairs = [_nmpc_limit(ctrl, X, R) for _ in range(3)]
    hand, qp = min(pairs, key=lambda p: float(np.median(p[0].wall)))
    print(f"  {'  limit: RTI by hand':24s} {_fmt(hand)}")
    print(f"  {'  limit: DAQP QP only':24s} {_fmt(qp)}")
    rec = recipe_for(plant)
    model = linearize(plant, equilibrium(plant, position=rec.position))
    lo, hi = plant.input_bounds
    lin = design_mpc(model, Ts=rec.Ts, horizon=ctrl.horizon, Q=np.diag(rec.Q), R=rec.R,
                     u_min=lo, u_max=hi)
    tl = _time_steps(lin, X, R)
    t = rows["daqp"]
    print(f"  {'  peer: linear mpc N=20':24s} {_fmt(tl)}   nmpc/mpc "
          f"x{_med(t) / _med(tl):5.2f}")
    verdict = "within" if _med(t) < 500e-6 else "OVER"
    print(f"  nmpc N = {ctrl.horizon} (daqp): median {_med(t) * 1e6:.0f} us, p99 "
          f"{np.percentile(t.wall, 99) * 1e6:.0f} us (CPU p99 "
          f"{np.percentile(t.cpu, 99) * 1e6:.0f} us), {verdict} the 500 us budget; "
          f"x{_med(t) / _med(hand):.2f} of the hand-written limit")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--plants", default="agh,inteco,inteco-rig,manna")
    ap.add_argument("--only", default="", help="comma-separated controllers (default all)")
    args = ap.parse_args()
    only = set(filter(None, args.only.split(",")))
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} "
          f"({os.cpu_count()} CPUs)")
    for name in args.plants.split(","):
        plant = get_plant(name)
        X, R = _trajectory(plant, args.steps)
        print(f"\n{name}: {len(X)} steps of a set-point step, per-step median (p99)")
        base = _time_steps(design_controller("lqi", plant), X, R)
        print(f"  {'lqi (linear peer)':24s} {_fmt(base)}")
        for cname in NONLINEAR_CONTROLLER_NAMES:
            if only and cname not in only:
                continue
            if cname == "nmpc":
                _bench_nmpc(plant, X, R, base)
                continue
            ctrl = design_controller(cname, plant)
            t = _time_steps(ctrl, X, R)
            print(f"  {cname:24s} {_fmt(t)}   x{_med(t) / _med(base):5.1f} of lqi")
            if cname == "flatness":
                from maglab.control.nonlinear.levitator import _invert_compiled

                lev = ctrl.levitator
                kind, th = lev._spec
                ts = _Timer(len(X))
                for k, x in enumerate(X):
                    ts.start()
                    _invert_compiled(kind, th, x, 0.0, lev.u_min, lev.u_max, lev.iv, 6)
                    ts.stop(k)
                print(f"  {'  limit: inversion only':24s} {_fmt(ts.skip(10))}")
    print(f"\nload average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
