"""The AGH thesis's units (seed 000): position in mm, velocity in m/s, current in A, time in ms.

maglab computes in SI; these helpers convert a model at the boundary so that tests and users can
compare with the thesis's printed numbers (``x1`` [mm] = 1000 ``x1`` [m], ``t`` [ms]).
"""

from __future__ import annotations

from maglab.linear.model import LinearModel

__all__ = ["to_thesis_units"]


def to_thesis_units(model: LinearModel) -> LinearModel:
    """Rescale an AGH model (states ``x1, x2, x3``) to mm, m/s, A and milliseconds.

    ``A`` and ``B`` become per millisecond, ``x1`` and an ``x1`` output are in mm; a discrete
    model keeps its matrices and gets ``dt`` in ms.
    """
    state_scale = [1e3 if n == "x1" else 1.0 for n in model.state_names]
    output_scale = [1e3 if n == "x1" else 1.0 for n in model.output_names]
    return model.scaled(
        state_scale=state_scale,
        input_scale=[1.0] * model.n_inputs,
        output_scale=output_scale,
        time_scale=1e-3,
        state_units=tuple("mm" if n == "x1" else u
                          for n, u in zip(model.state_names, model.state_units, strict=True)),
        output_units=tuple("mm" if n == "x1" else u
                           for n, u in zip(model.output_names, model.output_units, strict=True)),
    )
