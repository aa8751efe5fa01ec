"""One progress bar for long work (data sets, scoring, benchmarks): tqdm on stderr.

The bar shows the count, the rate and the ETA; it is drawn only when its stream is a
terminal and the caller did not ask for quiet, so logs, pipes and CI output get nothing.
tqdm is imported when a bar is made, not with this module.
"""

from __future__ import annotations

import sys
from typing import IO, Any, Iterable


#: tqdm's default layout, the rate always as units per second (tqdm turns a rate below 1/s
#: into seconds per unit): "desc:  40%|####      | 4/10 [00:02<00:03, 1.9 run/s, ...]"
BAR_FORMAT = "{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}, {rate_noinv_fmt}{postfix}]"


def progress(iterable: Iterable | None = None, *, total: float | None = None, desc: str = "",
             unit: str = "it", quiet: bool = False, file: IO[str] | None = None, **kw: Any) -> Any:
    """A ``tqdm`` bar over ``iterable`` (or a manual one of ``total`` units: ``.update(k)``).

    Args:
        iterable: what to iterate; None for a manual bar.
        total: number of units (default ``len(iterable)``); a float (e.g. simulated
            seconds) is shown with one decimal.
        desc: label in front of the bar.
        unit: name of one unit; the rate reads ``<unit>/s``.
        quiet: no bar at all (``--quiet``).
        file: stream (default ``sys.stderr``); not a terminal: no bar.
        kw: further ``tqdm`` options.

    Returns:
        The ``tqdm`` object (disabled, so silent, when quiet or not on a terminal); use it
        as a context manager or iterate it.
    """
    from tqdm import tqdm

    stream = sys.stderr if file is None else file
    kw.setdefault("bar_format", BAR_FORMAT if not isinstance(total, float) else
                  BAR_FORMAT.replace("{n_fmt}/{total_fmt}", "{n:.1f}/{total:.1f}"))
    return tqdm(iterable, total=total, desc=desc, unit=unit, file=stream, disable=quiet or not is_terminal(stream),
                dynamic_ncols=True, mininterval=0.5, **kw)


def is_terminal(stream: Any) -> bool:
    """True if ``stream`` is an open terminal (``isatty``); False for files, pipes, closed streams."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False
