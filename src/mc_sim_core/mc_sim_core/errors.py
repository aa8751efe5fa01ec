"""Domain errors of mc-sim."""

from __future__ import annotations


class McSimError(Exception):
    """Base class of all mc-sim errors."""


class ConfigError(McSimError):
    """Invalid configuration: names the file, the key path and what is allowed.

    Args:
        source: file (or other origin) the value came from.
        key: dotted key path inside that file, e.g. ``main_drive.R_A``.
        message: what is wrong and what is allowed (range, unit, type).
    """

    def __init__(self, source: str, key: str, message: str) -> None:
        self.source = str(source)
        self.key = key
        self.message = message
        where = f"{self.source}: {key}" if key else self.source
        super().__init__(f"{where}: {message}")

    def __reduce__(self):  # picklable across worker processes (multiprocessing)
        return (type(self), (self.source, self.key, self.message))


class SimulationError(McSimError):
    """A model became numerically invalid (NaN or inf) during a run.

    Args:
        model: model name, e.g. ``main_drive``.
        state: name of the first non-finite state variable.
        t: simulated time of detection in s.
        value: the offending value.
    """

    def __init__(self, model: str, state: str, t: float, value: float) -> None:
        self.model = model
        self.state = state
        self.t = t
        self.value = value
        super().__init__(
            f"numerical blow-up in model '{model}': state '{state}' = {value} at t = {t:.6f} s "
            "(reduce the step 'dt' or check the parameters)"
        )

    def __reduce__(self):  # picklable across worker processes (multiprocessing)
        return (type(self), (self.model, self.state, self.t, self.value))


class ForeignInputError(McSimError):
    """Two different messages for one tick on a lockstep input: a publisher that is not the
    graph's (or a second graph in the same domain) is driving the machine.

    Args:
        node: fully qualified name of the node that detected it.
        topic: the input topic.
        t: the tick's time in s.
        publishers: fully qualified names of the topic's publishers.
    """

    def __init__(self, node: str, topic: str, t: float, publishers: list[str]) -> None:
        self.node, self.topic, self.t, self.publishers = node, topic, t, list(publishers)
        super().__init__(
            f"node '{node}': two different messages on '{topic}' for the tick at t = {t:.6f} s; publishers of "
            f"the topic: {', '.join(publishers) or 'none left'}. Only the graph's own node may publish on a "
            "lockstep topic (lock the graph down with SROS2 enclaves); stopping")

    def __reduce__(self):
        return (type(self), (self.node, self.topic, self.t, self.publishers))
