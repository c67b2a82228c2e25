"""The estimator behind ``loads_node`` and its rebuilds off the executor thread."""
from __future__ import annotations

import dataclasses
import threading
from typing import Callable

from ullt_ros.estimation.estimator import EstimatorConfig, LoadEstimator
from ullt_ros.ros import params as P

__all__ = ["ModelHolder"]


def flow_config(config: EstimatorConfig, values: dict) -> EstimatorConfig:
    """``config`` with the flow parameters of ``values`` (no rebuild needed for these)."""
    return dataclasses.replace(config, **P.flow_settings(values))


class ModelHolder:
    """Holds the current ``LoadEstimator``; ``rebuild`` makes a new one from parameter values
    (blocking, or on a thread: ``current()`` is None meanwhile), ``apply_flow`` changes the flow
    settings in place. ``on_change(estimator or None, error)`` runs after every build."""

    def __init__(self, on_change: Callable[[LoadEstimator | None, str], None]):
        self._lock = threading.Lock()
        self._estimator: LoadEstimator | None = None
        self._values: dict = {}
        self._again = False
        self.rebuilding = False
        self.error = ""
        self.builds = 0
        self._on_change = on_change

    def current(self) -> LoadEstimator | None:
        with self._lock:
            return self._estimator

    def apply_flow(self, values: dict) -> None:
        with self._lock:
            self._values = dict(values)
            est = self._estimator
            if est is not None:
                est.config = flow_config(est.config, values)
        if est is not None:
            self._on_change(est, "")

    def rebuild(self, values: dict, blocking: bool) -> None:
        with self._lock:
            self._values = dict(values)
            if self.rebuilding:
                self._again = True
                return
            self.rebuilding = True
            if not blocking:
                self._estimator = None
        if blocking:
            self._work()
        else:
            threading.Thread(target=self._work, name="ullt_model_build", daemon=True).start()

    def _work(self) -> None:
        while True:
            with self._lock:
                values = dict(self._values)
            try:
                est: LoadEstimator | None = LoadEstimator(P.estimator_config(values))
                err = ""
            except Exception as exc:          # keep running; reported in diagnostics
                est, err = None, f"model build failed: {exc}"
            with self._lock:
                if self._again:
                    self._again = False
                    continue
                if est is not None:            # flow values set during the build
                    est.config = flow_config(est.config, self._values)
                self._estimator = est
                self.error = err
                self.rebuilding = False
                self.builds += 1
            self._on_change(est, err)
            return
