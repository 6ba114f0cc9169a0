import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from maglab.errors import QuantityError
from maglab.units import format_quantity, parse_quantity


@pytest.mark.parametrize(
    "text, kind, expected",
    [
        ("10mm", "length", 0.010),
        ("10 mm", "length", 0.010),
        ("0.01", "length", 0.01),
        ("2ms", "time", 0.002),
        ("1e-3", "time", 0.001),
        ("250us", "time", 250e-6),
        ("1.5cm", "length", 0.015),
        ("50%", "dimensionless", 0.5),
        ("500mA", "current", 0.5),
    ],
)
def test_parse_quantity(text, kind, expected):
    assert parse_quantity(text, kind) == pytest.approx(expected)


@pytest.mark.parametrize("text", ["10xx", "mm", "", "ten mm", "1..2mm", "nan", "inf mm"])
def test_malformed_length_is_a_clear_error(text):
    with pytest.raises(QuantityError, match="--at"):
        parse_quantity(text, "length", name="--at")


def test_wrong_kind_of_unit_names_allowed_units():
    with pytest.raises(QuantityError, match="allowed: m, cm, mm"):
        parse_quantity("2ms", "length", name="--at")


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_parse_format_roundtrip(value):
    text = format_quantity(value, "mm", "length", digits=17)
    assert math.isclose(parse_quantity(text.replace(" ", ""), "length"), value,
                        rel_tol=1e-12, abs_tol=1e-15)
