"""Validation helpers: clear errors naming the field and the allowed range."""

from __future__ import annotations

import math

import pytest

from wifi_nmpc_common import ConfigError, WifiNmpcError
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.validation import (
    reject_unknown_keys,
    require_choice,
    require_int,
    require_positive,
    require_range,
    require_vector,
)


def test_config_error_is_the_project_base_and_a_value_error() -> None:
    error = ConfigError("link.mcs", "must be in [0, 11]")
    assert isinstance(error, WifiNmpcError)
    assert isinstance(error, ValueError)
    assert str(error) == "link.mcs: must be in [0, 11]"
    assert error.field == "link.mcs"


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_require_positive_names_field_and_range(bad: float) -> None:
    with pytest.raises(ConfigError, match=r"twt\.wake_interval: must be in \(0, inf\)"):
        require_positive("twt.wake_interval", bad)


@pytest.mark.parametrize("bad", [math.nan, math.inf, "3", None, True])
def test_require_range_rejects_non_finite_and_non_numbers(bad: object) -> None:
    with pytest.raises(ConfigError, match="snr_db"):
        require_range("snr_db", bad, -10.0, 60.0)


def test_require_range_accepts_bounds_when_closed() -> None:
    assert require_range("x", 1, 1.0, 2.0) == 1.0
    with pytest.raises(ConfigError, match=r"\(1, 2\]"):
        require_range("x", 1, 1.0, 2.0, low_open=True)


def test_require_int_choice_vector_and_unknown_keys() -> None:
    assert require_int("n", 3.0, 1) == 3
    with pytest.raises(ConfigError, match=r"mcs: must be an integer in \[0, 11\], got 12"):
        require_int("mcs", 12, 0, 11)
    with pytest.raises(ConfigError, match="backend"):
        require_choice("backend", "osqp", ["ipopt", "fatrop"])
    assert require_vector("Q", [1, 2, 3], 3) == (1.0, 2.0, 3.0)
    with pytest.raises(ConfigError, match=r"Q\[1\]"):
        require_vector("Q", [1, math.nan, 3], 3)
    with pytest.raises(ConfigError, match=r"link\.snr: unknown key"):
        reject_unknown_keys("link", {"snr": 1}, ["snr_db"])


def test_child_rng_streams_are_stable_and_independent() -> None:
    a = child_rng(7, "link", "cmd").random(3)
    b = child_rng(7, "link", "cmd").random(3)
    c = child_rng(7, "link", "odom").random(3)
    assert (a == b).all()
    assert not (a == c).all()
