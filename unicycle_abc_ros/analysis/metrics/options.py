"""The settings of one analysis: settling bands, series length, stamp tolerances, the steady-state window."""

from __future__ import annotations

import math
from dataclasses import dataclass

from unicycle_abc_ros.errors import ConfigError

__all__ = ['AnalysisOptions']


@dataclass(frozen=True)
class AnalysisOptions:
    """Settings of one analysis. Bands define settling; ``max_points`` bounds each plotted series."""

    band_position_m: float = 0.02  # [m], settling band of sqrt(x_e^2 + y_e^2)
    band_heading_rad: float = 0.02  # [rad], settling band of |theta_e|
    max_points: int = 4000  # rows kept per plotted series (decimated by stride)
    stamp_tolerance_s: float = 5e-6  # [s], match of controller_state odom/reference stamps to messages
    hold_reference_s: float = 0.05  # [s], how far past the last reference sample odom may still be aligned
    steady_window_s: float = 10.0  # [s], the last part of a run that the steady-state figure covers

    def __post_init__(self) -> None:
        for name in ('band_position_m', 'band_heading_rad', 'stamp_tolerance_s', 'hold_reference_s', 'steady_window_s'):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                msg = f'{name} must be a finite number > 0, got {val!r}'
                raise ConfigError(msg)
        if self.max_points < 2:
            msg = f'max_points must be >= 2, got {self.max_points!r}'
            raise ConfigError(msg)
