"""Root conftest: keep ROS 2 traffic of a test run on this host, in its own domain.

Loaded by pytest before any test module, hence before anything imports rclpy.
`make test` and .ci/run set both variables already; this covers a bare
`.venv/bin/python -m pytest`.
"""

import os

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# Domain ids 1..101 (0 is the default everyone else uses).
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 101))
