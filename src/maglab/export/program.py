"""What a generator hands to the writer: the pieces of one ``NAME.h`` / ``NAME.c`` pair.

A generator (linear form, gain-scheduled PID, OSQP MPC) fills a :class:`CProgram`; the writer
(:mod:`maglab.export.writer`) turns it into the two files of the API of issue 16. Statements
are C text with ``T`` standing for nothing: the generator writes the scalar type itself
(``program.scalar.name``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from maglab.export.ctext import Scalar

__all__ = ["CProgram", "Coef", "combination"]


@dataclass
class CProgram:
    """The parts of one export.

    Attributes
    ----------
    scalar : Scalar
        ``double`` or ``float`` (``--float32``).
    n_measurements, n_inputs : int
        Lengths of ``y`` and ``u`` in ``NAME_step``.
    Ts : float
        Sampling period [s].
    measurement_doc : list[str]
        One line per entry of ``y`` (name and unit).
    fields : list[str]
        Members of ``NAME_t`` (declarations without the trailing ``;``).
    init, step : list[str]
        Statements of ``NAME_init`` and ``NAME_step`` (``c`` the state, ``y``, ``reference``,
        ``u`` the arguments).
    constants : list[str]
        File-scope ``static const`` tables of the ``.c`` file.
    includes : list[str]
        Extra ``#include`` targets of the ``.c`` file (``<math.h>``, the OSQP workspace).
    provenance : list[str]
        Comment lines: where every constant comes from.
    extra_files : dict[str, str]
        Further files of the export (relative path -> text): OSQP's generated solver.
    notes : list[str]
        Comment lines about the generated code's limits (e.g. OSQP's static workspace).
    info : dict
        Facts for :class:`~maglab.export.api.CExport.info` (e.g. the DAQP export's static
        scalars and ints: ``static_scalars``, ``static_ints``).
    """

    scalar: Scalar
    n_measurements: int
    n_inputs: int
    Ts: float
    measurement_doc: list[str] = field(default_factory=list)
    fields: list[str] = field(default_factory=list)
    init: list[str] = field(default_factory=list)
    step: list[str] = field(default_factory=list)
    constants: list[str] = field(default_factory=list)
    includes: list[str] = field(default_factory=list)
    provenance: list[str] = field(default_factory=list)
    extra_files: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    info: dict = field(default_factory=dict)
    kind: str = "linear"


#: A matrix entry: a number (written as a literal, skipped when zero) or a C expression
#: (a variable computed at run time, e.g. a scheduled gain).
Coef = float | str


def combination(scalar: Scalar, terms, start: Coef | None = None) -> str:
    """The C expression ``start + sum(coef * x)`` evaluated left to right (the order of the
    compiled loop's accumulation), exact zeros dropped, ``1`` and ``-1`` written without a
    product. ``terms`` are ``(coef, expr)`` pairs. An empty sum is ``0``."""
    parts: list[str] = []
    if start is not None and not (isinstance(start, float | int) and float(start) == 0.0):
        parts.append(start if isinstance(start, str) else scalar.lit(start))
    for coef, expr in terms:
        if isinstance(coef, str):
            parts.append(("+ " if parts else "") + f"{coef} * {expr}")
            continue
        a = float(coef)
        if a == 0.0:
            continue
        if a == 1.0:
            term, sign = expr, "+"
        elif a == -1.0:
            term, sign = expr, "-"
        elif a < 0:
            term, sign = f"{scalar.lit(-a)} * {expr}", "-"
        else:
            term, sign = f"{scalar.lit(a)} * {expr}", "+"
        if parts:
            parts.append(f"{sign} {term}")
        else:
            parts.append(term if sign == "+" else f"-{term}")
    if not parts:
        return scalar.lit(0.0)
    return " ".join(parts)
