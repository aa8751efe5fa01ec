import math

from mc_sim_diag.detector import ERROR, OK, Alarm, DetectorMixin, DetectorStatus


class WindowDrop(DetectorMixin):
    """Alarm when the spindle current's mean over a 50-sample window drops by drop_A from the window before."""
    requires = ("spindle.I_A", "nc.omega_M_set", "nc.v_set")  # a sample holds exactly these channels
    window, drop_A = 50, 1.0  # samples (50 ms at 1 kHz), A
    score, status = math.nan, DetectorStatus(OK, "monitoring")  # after every sample: alarm at score >= 1

    @classmethod
    def create(cls, params, machine):  # params: None (no params_class); machine: z, gear_ratio, sample rate
        det = cls()
        det.reset()
        return det

    def reset(self):
        self.events, self.score, self.status = [], math.nan, type(self).status
        self._sp, self._acc, self._last = None, [], None

    def alarms(self):
        return list(self.events)

    def update(self, t, sample):
        self.score, sp = math.nan, (sample["nc.omega_M_set"], sample["nc.v_set"])
        if sp != self._sp or min(sp) <= 0:  # a set-point change, or not cutting: start over
            self._sp, self._acc, self._last = sp, [], None
            return None
        self._acc.append(sample["spindle.I_A"])
        if len(self._acc) == self.window:
            mean, self._acc = sum(self._acc) / self.window, []
            if self._last is not None:
                self.score = (self._last - mean) / self.drop_A
            self._last = mean
        if self.score >= 1:
            self.events.append(Alarm(t, self.score, channel="spindle.I_A"))
            self.status = DetectorStatus(ERROR, f"spindle current dropped at t = {t:.3f} s")
            return self.events[-1]
        return None
