"""Root conftest: keep ROS 2 traffic of a test run on this host, in its own domain.

Loaded by pytest before any test module, hence before anything imports rclpy.
`make test` and .ci/run set both variables already; this covers a bare
`.venv/bin/python -m pytest`.
"""

import os

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# Domain ids 1..101 (0 is the default everyone else uses).
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 101))

#: largest domain id Fast DDS accepts with the default port mapping (ports 7400 + 250 d)
DOMAIN_MAX = 232


def _domain_error() -> str | None:
    """What is wrong with ROS_DOMAIN_ID / MC_SIM_TEST_DOMAINS, or None (rclpy fails on a bad
    id without saying which, and the test run ends with no summary)."""
    dom = os.environ["ROS_DOMAIN_ID"]
    if not (dom.isdigit() and int(dom) <= DOMAIN_MAX):
        return f"ROS_DOMAIN_ID={dom!r}: expected a whole number in [0, {DOMAIN_MAX}]"
    rng = os.environ.get("MC_SIM_TEST_DOMAINS")
    if rng is not None:
        parts = rng.split("-")
        if not (len(parts) == 2 and all(p.isdigit() for p in parts)
                and 0 <= int(parts[0]) <= int(parts[1]) <= DOMAIN_MAX):
            return (f"MC_SIM_TEST_DOMAINS={rng!r}: expected LO-HI with 0 <= LO <= HI <= {DOMAIN_MAX} "
                    "(the domain ids the node-graph tests cycle through)")
    return None


def pytest_configure(config):
    import pytest

    err = _domain_error()
    if err is not None:
        raise pytest.UsageError(err)
