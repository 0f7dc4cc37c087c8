"""The study tests' row comparison says where two studies differ."""

from __future__ import annotations

import math

import pytest

from tests.study.conftest import assert_same_rows


def _rows():
    return [{"run_id": f"d{d:06d}-{v}", "status": "ok", "rms_ex": 0.1 * d + (v == "pid"),
             "reason": ""} for d in range(3) for v in ("asmc", "pid")]


def test_equal_rows_pass_bit_for_bit_nan_equal_to_nan():
    a, b = _rows(), _rows()
    a[2]["rms_ex"] = b[2]["rms_ex"] = math.nan
    assert_same_rows(a, b)


def test_a_different_value_names_the_run_the_column_and_both_values():
    a, b = _rows(), _rows()
    b[3]["rms_ex"] = math.nextafter(a[3]["rms_ex"], 1.0)  # one ulp
    b[5]["status"] = "failed"
    with pytest.raises(AssertionError) as info:
        assert_same_rows(a, b)
    text = str(info.value)
    assert text.startswith(f"run 'd000001-pid' (row 3), column 'rms_ex': {a[3]['rms_ex']!r} != "
                           f"{b[3]['rms_ex']!r}")
    assert "2 cells differ, in runs ['d000001-pid', 'd000002-pid']" in text


def test_nan_against_a_number_differs():
    a, b = _rows(), _rows()
    a[0]["rms_ex"] = math.nan
    with pytest.raises(AssertionError, match=r"run 'd000000-asmc' \(row 0\), column 'rms_ex'"):
        assert_same_rows(a, b)


def test_missing_runs_and_columns_are_named():
    a, b = _rows(), _rows()[:-1]
    with pytest.raises(AssertionError, match=r"6 rows against 5; runs only in the first: "
                                             r"\['d000002-pid'\], only in the second: \[\]"):
        assert_same_rows(a, b)
    b = _rows()
    del b[1]["reason"]
    with pytest.raises(AssertionError, match=r"run 'd000000-pid' \(row 1\): columns only in "
                                             r"the first: \['reason'\], only in the second: \[\]"):
        assert_same_rows(a, b)
