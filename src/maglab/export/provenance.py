"""Where an export's constants come from: the design file (SHA-256), the plant, the
operating point and the period, written as comment lines at the top of both files."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

__all__ = ["file_digest", "provenance_lines"]


def file_digest(path) -> str:
    """SHA-256 of the file at ``path`` (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _op_lines(what: str, model) -> list[str]:
    op = getattr(model, "op", None)
    if op is None:
        return [f"{what} operating point: none (deviations from zero)"]
    xs = ", ".join(f"{n} = {v:.10g}" for n, v in zip(op.state_names, np.asarray(op.x),
                                                        strict=True))
    us = ", ".join(f"{n} = {v:.10g}" for n, v in zip(op.input_names, np.asarray(op.u),
                                                        strict=True))
    return [f"{what} operating point ({op.plant}): {xs}; {us}"]


def provenance_lines(ctrl, est, *, controller_file=None, estimator_file=None,
                     float32: bool) -> list[str]:
    """Comment lines naming the designs, their files' hashes, plant, operating point, Ts."""
    import maglab

    def source(obj, path, what):
        model = getattr(obj, "model", None)
        label = getattr(obj, "method", None) or type(obj).__name__
        lines = [f"{what}: {label} ({type(obj).__name__}), Ts = {obj.Ts!r} s"]
        if path is not None:
            lines.append(f"  from {Path(path).name}, sha256 {file_digest(path)}")
        else:
            lines.append("  from a design object in memory (no file)")
        if model is not None:
            lines += ["  " + line for line in _op_lines("design", model)]
        return lines

    lines = [f"maglab {maglab.__version__}; scalar type "
             f"{'float (--float32)' if float32 else 'double'}."]
    lines += source(ctrl, controller_file, "controller")
    if est is not None:
        lines += source(est, estimator_file, "estimator")
    if type(ctrl).__name__ == "MpcController":
        lines.append("Every constant below is an entry of the MpcController's QP and maps")
        lines.append("(maglab.control.mpc, maglab.control.qp_solvers) or of the estimator's")
        lines.append("form (maglab.linear.forms: Ae Be Le ce), rounded to the scalar type.")
        return lines
    lines.append("Every constant below is an entry of these designs' runtime forms")
    lines.append("(maglab.linear.forms: controller Ac Bc Cc Dc Bs Fc w0 u0 xc0 u_min u_max,")
    lines.append("estimator Ae Be Le ce), rounded to the scalar type.")
    return lines
