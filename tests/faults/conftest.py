"""Fixtures of the fault suite: a ROS domain whose participants orchestrate can watch."""

from __future__ import annotations

import pytest

from wifi_nmpc_common.dds_domain import owned_domain


@pytest.fixture
def watched_domain() -> int:
    """A free ROS domain below the ephemeral port range (foreign participants detectable).

    Picked (and its lock released) now; the test's orchestrate takes it again.
    """
    with owned_domain(None) as domain:
        return domain


@pytest.fixture
def watched_env(ros_env: dict[str, str], watched_domain: int) -> dict[str, str]:
    """``ros_env`` on :func:`watched_domain`."""
    return {**ros_env, "ROS_DOMAIN_ID": str(watched_domain)}
