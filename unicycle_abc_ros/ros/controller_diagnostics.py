"""The controller's ``/diagnostics``: what its steps and inputs did in one period, and the status that reports it.

The node counts into a :class:`StepCounters` and, once per :data:`DIAGNOSTICS_PERIOD_S`, publishes
:func:`diagnostics_msg` of it and starts a new one: WARN while it braked, met the singularity,
saturated or rejected input, OK otherwise, with the counts, the estimates and the input ages.
"""

from __future__ import annotations

import math
from collections import Counter

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from unicycle_abc_ros.contract import TOPIC_ODOM, TOPIC_REFERENCE
from unicycle_abc_ros.core.laws import Estimates

__all__ = ['DIAGNOSTICS_PERIOD_S', 'StepCounters', 'diagnostics_msg']

DIAGNOSTICS_PERIOD_S = 1.0  # [s, node clock]


class StepCounters:
    """What happened since the last diagnostics message."""

    def __init__(self) -> None:
        self.steps = 0
        self.braking = 0
        self.saturated = 0
        self.in_band = 0
        self.singular = 0
        self.received = {TOPIC_ODOM: 0, TOPIC_REFERENCE: 0}  # messages that reached the node, accepted or not
        self.rejected = {TOPIC_ODOM: Counter(), TOPIC_REFERENCE: Counter()}  # topic -> fault -> messages
        self.ages: dict[str, list[float]] = {TOPIC_ODOM: [], TOPIC_REFERENCE: []}  # [s], per tracking step


def diagnostics_msg(
    c: StepCounters, node_name: str, law: str, estimates: Estimates, last_reasons: list[str], stamp: TimeMsg
) -> DiagnosticArray:
    """The status of one period of ``node_name`` (its fully qualified name); ``last_reasons``: why it last braked."""
    level, problems = DiagnosticStatus.OK, []
    if c.braking:
        problems.append(f'braking in {c.braking} steps: {"; ".join(last_reasons) or "law"}')
    if c.singular:
        problems.append(f'w_bar = 0 in {c.singular} steps (adaptive_unguarded)')
    if c.in_band:
        problems.append(f'w_bar inside the singularity band in {c.in_band} steps')
    if c.saturated:
        problems.append(f'saturated in {c.saturated} steps')
    for topic, faults in c.rejected.items():
        if faults:
            kinds = ', '.join(f'{n} {fault}' for fault, n in faults.most_common())
            problems.append(f'rejected {sum(faults.values())} {topic} messages ({kinds})')
    if problems:
        level = DiagnosticStatus.WARN
    ages = [
        KeyValue(key=f'{topic}_age_{stat}_ms', value=f'{value * 1e3:.3f}' if math.isfinite(value) else 'nan')
        for topic, values in c.ages.items()
        for stat, value in zip(('p50', 'max'), _median_and_max(values), strict=True)
    ]
    status = DiagnosticStatus(
        level=level,
        name=f'{node_name}: tracking',
        message='; '.join(problems) or f'tracking ({law})',
        hardware_id='',
        values=[
            KeyValue(key='law', value=law),
            KeyValue(key='steps_tracking', value=str(c.steps)),
            KeyValue(key='steps_braking', value=str(c.braking)),
            KeyValue(key='steps_saturated', value=str(c.saturated)),
            KeyValue(key='steps_in_singularity_band', value=str(c.in_band)),
            KeyValue(key='received_odom', value=str(c.received[TOPIC_ODOM])),
            KeyValue(key='received_reference', value=str(c.received[TOPIC_REFERENCE])),
            KeyValue(key='rejected_odom', value=str(sum(c.rejected[TOPIC_ODOM].values()))),
            KeyValue(key='rejected_reference', value=str(sum(c.rejected[TOPIC_REFERENCE].values()))),
            KeyValue(key='v_hat', value=f'{estimates.v_hat:.6g}'),
            KeyValue(key='omega_hat', value=f'{estimates.omega_hat:.6g}'),
            *ages,
        ],
    )
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = stamp
    return msg


def _median_and_max(values: list[float]) -> tuple[float, float]:
    """p50 and max of the input ages of one diagnostics period (NaN when it had no tracking step)."""
    if not values:
        return math.nan, math.nan
    ordered = sorted(values)
    return ordered[len(ordered) // 2], ordered[-1]
