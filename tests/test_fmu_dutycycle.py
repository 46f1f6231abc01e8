"""models.dutycycle: the table behind the DutyCycle FMU."""
import bisect

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from models.dutycycle import DutyCycle, parse_table
from models.machines import ParameterError


def _reference(ts, ys, t):
    """Independent piecewise-linear evaluation (bisect), held outside the table."""
    if t <= ts[0]:
        return ys[0]
    if t >= ts[-1]:
        return ys[-1]
    k = bisect.bisect_right(ts, t) - 1
    w = (t - ts[k]) / (ts[k + 1] - ts[k])
    return ys[k] + w * (ys[k + 1] - ys[k])


@settings(max_examples=40)
@given(st.lists(st.tuples(st.floats(0.01, 5), st.floats(-1, 1), st.floats(-1e4, 1e4)), min_size=1, max_size=8),
       st.floats(-1.0, 45.0))
def test_interpolation_matches_independent_reference(rows, t):
    ts = [float(x) for x in np.cumsum([r[0] for r in rows])]
    text = "; ".join(f"{tt!r} {v!r} {F!r}" for tt, (_, v, F) in zip(ts, rows))
    cyc = DutyCycle.from_text(text)
    v, F, M = cyc.at(t)
    assert v == pytest.approx(_reference(ts, [r[1] for r in rows], t), rel=1e-12, abs=1e-12)
    assert F == pytest.approx(_reference(ts, [r[2] for r in rows], t), rel=1e-12, abs=1e-9)
    assert M == 0.0


def test_text_forms_and_fourth_column():
    a = parse_table("0, 0, 0, 1\n2, 0.2, 10, 3")
    b = parse_table("0 0 0 1; 2 0.2 10 3;")
    np.testing.assert_array_equal(a, b)
    assert DutyCycle.from_text("0 0 0 1; 2 0.2 10 3").at(1.0) == (0.1, 5.0, 2.0)


@pytest.mark.parametrize("text, words", [
    ("", "at least one row"),
    ("0 0", "3 or 4 values"),
    ("0 0 x", "not numeric"),
    ("0 0 nan", "non-finite"),
    ("0 0 0; 1 0 0; 1 0 0", "strictly increase"),
])
def test_bad_tables_name_the_parameter(text, words):
    with pytest.raises(ParameterError) as exc:
        DutyCycle.from_text(text, "table")
    assert "table" in str(exc.value) and words in str(exc.value)


def test_nan_time_is_rejected():
    with pytest.raises(ParameterError, match="t must be finite"):
        DutyCycle.from_text("0 0 0").at(float("nan"))
