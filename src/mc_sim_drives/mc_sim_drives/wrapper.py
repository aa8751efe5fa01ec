"""The part every stateful drive wrapper shares: parameters, step, state vector, time,
reset, non-finite check and state lookup by name (the kernels stay in each model module)."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from mc_sim_core.params import as_jit


class DriveModel:
    """Base of :class:`~mc_sim_drives.dc_spindle_drive.DcSpindleDrive`,
    :class:`~mc_sim_drives.pmsm_feed_drive.PmsmFeedDrive` and
    :class:`~mc_sim_drives.pwm_dc_spindle_drive.PwmDcSpindleDrive`.

    Subclasses set :attr:`STATE_NAMES`, :attr:`check_step` (``(params, dt, source, key)``,
    raises ConfigError) and :meth:`_initial` (the state at rest, and any extra state arrays
    such as a dead-time buffer in :attr:`buffers`).

    Args:
        params: validated parameter dataclass of the model.
        dt: fixed step in s (refused by ``check_step`` if too coarse).
        source, key: origin of ``dt`` for error messages.
    """

    STATE_NAMES: tuple[str, ...] = ()
    check_step: Callable[..., None]

    def __init__(self, params: Any, dt: float, source: str = "<arguments>", key: str = "dt") -> None:
        type(self).check_step(params, dt, source, key)
        self.params = params
        self.dt = float(dt)
        self.p = as_jit(params)
        self.buffers: dict[str, np.ndarray] = {}
        self.reset()

    def _initial(self) -> None:  # pragma: no cover - abstract
        """Set ``self.state`` (and ``self.buffers``) to the initial state."""
        raise NotImplementedError

    def set_kernel_params(self, p: tuple) -> None:
        """Continue with other kernel parameters ``p`` (an :func:`~mc_sim_core.params.as_jit`
        tuple of this model's parameters, e.g. an axis fault taking effect); the state is
        kept and :attr:`params` stays the parameters the model was built with. The caller
        has validated them (ranges, ``check_step``)."""
        self.p = p

    def reset(self) -> None:
        """Back to the initial state."""
        self._initial()
        self.steps = 0

    @property
    def t(self) -> float:
        """Simulated time since start / reset, s."""
        return self.steps * self.dt

    def finite_check(self) -> str | None:
        """Name of the first non-finite state (or extra state array), else None."""
        bad = np.flatnonzero(~np.isfinite(self.state))
        if bad.size:
            return self.STATE_NAMES[int(bad[0])]
        for name, arr in self.buffers.items():
            if not np.all(np.isfinite(arr)):
                return name
        return None

    def value(self, name: str) -> float:
        """State variable by name."""
        return float(self.state[self.STATE_NAMES.index(name)])
