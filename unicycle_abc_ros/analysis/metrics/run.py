"""The metrics of one run as one typed value, composed of each concern's result, and ``metrics.json``.

:class:`RunMetrics` is what :class:`~.analyzer.RunAnalyzer` returns; ``metrics.json`` is written
from it (:class:`MetricsFile`) and read back into it, through :mod:`.codec`: a field's name is its
JSON key, so a dotted path such as ``errors.position_m.rms`` reads the same in both.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from unicycle_abc_ros.analysis.metrics import codec
from unicycle_abc_ros.analysis.metrics.alignment import Samples
from unicycle_abc_ros.analysis.metrics.codec import OMIT_IF_NONE
from unicycle_abc_ros.analysis.metrics.commands import Effort, Wheels
from unicycle_abc_ros.analysis.metrics.diagnostics import Diagnostics
from unicycle_abc_ros.analysis.metrics.estimates import Estimates
from unicycle_abc_ros.analysis.metrics.ground_truth import TRUTH_COLUMNS, Drift
from unicycle_abc_ros.analysis.metrics.options import AnalysisOptions
from unicycle_abc_ros.analysis.metrics.timing import Timing
from unicycle_abc_ros.analysis.metrics.tracking import Settling, TrackingErrors
from unicycle_abc_ros.core.controller import ControllerConfig, config_from_dict, config_to_dict
from unicycle_abc_ros.errors import ConfigError

__all__ = ['MetricsFile', 'RunMetrics', 'RunResult', 'RunSeries', 'flatten', 'json_safe', 'read_metrics']


@dataclass(frozen=True)
class RunMetrics:
    """Every metric of one run. The three ground-truth blocks are None (and absent from the JSON)
    for a bag without ground truth."""

    label: str
    bag: str  # the bag's path as given
    duration_s: float  # [s], the odom span on the loop clock
    recording_duration_s: float | None  # [s], the bag's span of log times
    law: str | None  # the controller's law (config.law), None without controller_config
    rate_hz: float | None  # [Hz], the control rate of the last controller_config
    config: ControllerConfig | None  # the last controller_config (JSON: its fields plus rate_hz)
    config_changes: int  # controller_config messages after the first
    samples: Samples
    errors: TrackingErrors  # tracking as odometry sees it
    settling: Settling
    effort: Effort
    wheels: Wheels
    estimates: Estimates
    timing: Timing
    diagnostics: Diagnostics
    true_errors: TrackingErrors | None = field(default=None, metadata=OMIT_IF_NONE)
    true_settling: Settling | None = field(default=None, metadata=OMIT_IF_NONE)
    drift: Drift | None = field(default=None, metadata=OMIT_IF_NONE)

    def __post_init__(self) -> None:
        if self.config is not None and self.law != self.config.law:
            msg = f"law {self.law!r} is not the config's law {self.config.law!r}"
            raise ConfigError(msg)

    def to_dict(self) -> dict[str, Any]:
        """The nested dict of ``metrics.json`` (non-finite floats kept; :func:`json_safe` turns them to null)."""
        out = codec.to_dict(self)
        out['config'] = None if self.config is None else config_to_dict(self.config) | {'rate_hz': self.rate_hz}
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = 'run') -> RunMetrics:
        """Inverse of :meth:`to_dict`; raises ConfigError on a missing, unknown or invalid entry."""
        missing = [k for k in ('law', 'config') if not isinstance(data, dict) or k not in data]
        if missing:
            msg = f'{where}: missing {", ".join(missing)}'
            raise ConfigError(msg)
        raw = data['config']
        if raw is not None and not isinstance(raw, dict):
            msg = f'{where}.config: expected an object or null'
            raise ConfigError(msg)
        # The config block is ControllerConfig's own JSON (config_to_dict plus rate_hz): decoded apart.
        config = None if raw is None else config_from_dict({k: v for k, v in raw.items() if k != 'rate_hz'})
        plain = codec.from_dict(cls, {**data, 'law': None, 'config': None}, where)
        return dataclasses.replace(plain, law=data['law'], config=config)


class RunSeries(NamedTuple):
    """Decimated time series for the figures. Times [s] are loop-clock seconds from the first stamp."""

    track: np.ndarray  # columns TRACK_COLUMNS
    commands: np.ndarray  # t [s], u1 [m/s], u2 [rad/s], on the loop clock
    estimates: np.ndarray  # t [s], v_hat [m/s], omega_hat [rad/s]
    wheels: np.ndarray  # t [s], left [rad/s], right [rad/s]
    truth: np.ndarray = np.empty((0, len(TRUTH_COLUMNS)))  # columns TRUTH_COLUMNS; no rows without ground truth


class RunResult(NamedTuple):
    label: str
    metrics: RunMetrics
    series: RunSeries


def json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float as None (JSON has no NaN or infinity)."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


@dataclass(frozen=True)
class MetricsFile:
    """``metrics.json``: the options of the analysis and the metrics of each run, in order."""

    options: AnalysisOptions
    runs: tuple[RunMetrics, ...]

    def to_dict(self) -> dict[str, Any]:
        return {'options': dataclasses.asdict(self.options), 'runs': [json_safe(r.to_dict()) for r in self.runs]}

    def write(self, path: Path | str) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2, sort_keys=False) + '\n')

    @classmethod
    def from_dict(cls, doc: Any, where: str = 'metrics') -> MetricsFile:
        if (
            not isinstance(doc, dict)
            or not isinstance(doc.get('options'), dict)
            or not isinstance(doc.get('runs'), list)
        ):
            msg = f'{where}: not a metrics document (expected "options" and "runs")'
            raise ConfigError(msg)
        try:
            options = AnalysisOptions(**doc['options'])
        except TypeError as err:
            msg = f'{where}: invalid options ({err})'
            raise ConfigError(msg) from err
        runs = tuple(RunMetrics.from_dict(r, f'{where}: runs[{i}]') for i, r in enumerate(doc['runs']))
        return cls(options, runs)

    @classmethod
    def read(cls, path: Path | str) -> MetricsFile:
        """The typed content of a ``metrics.json`` that ``analyze`` wrote."""
        try:
            doc = json.loads(Path(path).read_text())
        except (OSError, ValueError) as err:
            msg = f'{path}: cannot read metrics ({err})'
            raise ConfigError(msg) from err
        return cls.from_dict(doc, str(path))


def read_metrics(path: Path | str) -> MetricsFile:
    """:meth:`MetricsFile.read`: ``read_metrics(out / 'metrics.json').runs[0].errors.steady_position_rms_m``."""
    return MetricsFile.read(path)


def flatten(metrics: dict, prefix: str = '') -> dict[str, object]:
    """``{'a': {'b': 1}}`` -> ``{'a.b': 1}``, for CSV columns. The ``config`` block is left out."""
    out: dict[str, object] = {}
    for key, val in metrics.items():
        if key == 'config' and not prefix:
            continue
        name = f'{prefix}{key}'
        if isinstance(val, dict):
            out.update(flatten(val, name + '.'))
        else:
            out[name] = val
    return out
