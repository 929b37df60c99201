#!/usr/bin/env python3
"""Write the measured table of RELIABILITY.md from the figures a run of the reliability suite wrote.

    RELIABILITY_RESULTS=/tmp/reliability.json .venv/bin/python -m pytest test/reliability/
    .venv/bin/python tools/render_reliability.py /tmp/reliability.json            # rewrites RELIABILITY.md

Each test of the suite records one row (``reliability_harness.record``): the fault, what was
injected, what was asserted, the figures it measured, and its own name. This replaces the text
between the two table markers of RELIABILITY.md with those rows, in a fixed order, and leaves the
rest of the file alone.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

BEGIN = '<!-- reliability-table:begin -->'
END = '<!-- reliability-table:end -->'

#: Rows in the order of the issue's list of faults.
ORDER = (
    'odom_dropout_short', 'odom_dropout_long', 'odom_delay_jitter', 'odom_delay_long',
    'odom_reorder', 'odom_duplicate', 'odom_frozen_stamp', 'odom_teleport_1m', 'odom_teleport_pi',
    'non_finite', 'bad_quaternion', 'wrong_frame', 'reference_loss', 'reference_jump',
    'reference_line', 'reference_figure_eight', 'clock_backwards', 'clock_stall', 'saturation_windup',
    'plant_killed', 'controller_killed', 'recorder_sigkill', 'parameter_fuzzing',
    'timing_no_delay_timer', 'timing_no_delay_odom',
    'timing_odom_delay_0.05_on', 'timing_odom_delay_0.05_off', 'timing_odom_delay_0.1_on',
    'timing_odom_delay_0.1_off', 'timing_odom_delay_0.2_on', 'timing_odom_delay_0.2_off',
    'timing_reference_delay_0.05_on', 'timing_reference_delay_0.05_off', 'timing_reference_delay_0.1_on',
    'timing_reference_delay_0.1_off', 'timing_beyond_max_prediction',
    'whole_run_inputs', 'whole_run_clock', 'whole_run_processes',
)  # fmt: skip

#: figure key -> label, in the order shown; times are node-clock seconds (simulated in the lockstep
#: and clock modules) unless the key says wall. Keys not listed are shown after these, as they are.
LABELS = {
    'time_to_brake_s': '**brake {} s**',
    'time_to_stop_s': '**robot stopped {} s** after the last command it applied',
    'robot_stopped_after_kill_wall_s': '{} s (wall) after the kill',
    'controller_held_s': 'controller held by Fast DDS {} s',
    'plant_held_s': 'plant held by Fast DDS {} s',
    'time_to_zero_wall_s': '**zero {} s** (wall) after the last tick',
    'time_to_resume_s': 'resume {} s',
    'time_to_resume_wall_s': 'resume {} s (wall)',
    'time_to_recover_s': '**recover {} s**',
    'time_to_recover_jumped_s': '**recover {} s** (jumped)',
    'time_to_recover_after_clear_s': '**{} s** (cleared)',
    'time_to_recover_hedged_s': '**recover {} s** (hedged)',
    'time_to_recover_off_after_reset_s': '{} s (anti-windup off, after reset)',
    'messages_lost': '**lost {}**',
    'lost_span_s': 'the last {} s',
    'messages_saved': 'saved {}',
    'silent_s': 'silent {} s',
    'stamp_age_used_s': 'odom age used {} s',
    'max_error_during_m': 'error during {} m',
    'max_error_m': 'max error {} m',
    'max_error_second_half_m': 'second half {} m',
    'max_error_last_quarter_m': 'last quarter {} m',
    'error_after_jump': 'jump seen {} (m or rad)',
    'true_error_while_jumped': 'true error meanwhile {} (m or rad)',
    'omega_hat_excursion_hedged': 'max |ω̂ - ω_r| hedged {}',
    'omega_hat_excursion_off': 'off {}',
    'out_of_order_sent': 'sent out of order {}',
    'duplicates_sent': 'duplicates sent {}',
    'poisoned_sent': 'poisoned sent {}',
    'poisoned_used': 'used {}',
    'rejected_norm_2': 'rejected (norm 2) {}',
    'used_norm_1.005': 'used (norm 1.005) {}',
    'rejected': 'rejected {}',
    'lost_at_most': 'not received at most {}',
    'used': 'used {}',
    'zero_commands': 'zero commands {}',
    'braked_steps': 'steps braked on the new time line {}',
    'zeros_during_stall': 'zeros published while stalled {}',
    'plant_down_s': 'plant down {} s (wall)',
    'moving_again_after_kill_wall_s': 'moving again {} s (wall) after the kill',
    'controller_down_s': 'controller down {} s (wall)',
    'controller_start_to_moving_s': 'new controller moving {} s after its start',
    'zeros_from_new_controller': 'its zeros first {}',
    'sets': 'sets {}',
    'values_rejected': 'values rejected {}',
    'distinct_reasons': 'distinct reasons {}',
    'commands_during': 'commands meanwhile {}',
    'fuzz_wall_s': 'in {} s',
    'commands_checked': 'commands checked {}',
    'wheel_speeds_checked': 'wheel speeds {}',
    'states_with_their_command': 'steps with their command {}',
    'sim_s': 'over {} s',
    'warnings': 'warnings {}',
    'steady_state_rms_mm': '**steady-state {} mm** (RMS, true)',
    'iae_m_s': 'IAE {} m s',
    'max_error_mm': 'max {} mm',
    'window_s': 'over {} s',
    'reported_vs_true_p50_mm': 'reported vs true error p50 {} mm',
    'reported_vs_true_max_mm': 'max {} mm',
    'odom_age_p50_ms': 'odom age used p50 {} ms',
    'odom_age_max_ms': 'max {} ms',
    'reference_age_p50_ms': 'reference age p50 {} ms',
    'reference_age_max_ms': 'max {} ms',
    'max_abs_v': 'max |v| {} m/s',
    'max_abs_omega': '|ω| {} rad/s',
    'max_abs_wheel': '|wheel| {} rad/s',
    'v_hat_range': 'v̂ ∈ {}',
    'omega_hat_range': 'ω̂ ∈ {}',
}


def _number(value: float) -> str:
    if isinstance(value, (bool, int)):
        return str(value)
    if not math.isfinite(value):
        return str(value)
    return f'{value:.3g}' if abs(value) < 100 else f'{value:.0f}'


def _value(value: object) -> str:
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_value(v) for v in value) + ']'
    if isinstance(value, dict):
        return ', '.join(f'{k} {_value(v)}' for k, v in value.items())
    if isinstance(value, (int, float)):
        return _number(value)
    return str(value)


def figures_text(figures: dict[str, object]) -> str:
    keys = [k for k in LABELS if k in figures] + [k for k in figures if k not in LABELS]
    parts = []
    for key in keys:
        label = LABELS.get(key, key.replace('_', ' ') + ' {}')
        parts.append(label.format(_value(figures[key])))
    return '; '.join(parts)


def table(rows: dict[str, dict]) -> str:
    keys = [k for k in ORDER if k in rows] + sorted(k for k in rows if k not in ORDER)
    lines = ['| fault | injected | asserted | measured | test |', '|---|---|---|---|---|']
    for key in keys:
        r = rows[key]
        cells = [r['fault'], r['injected'], r['asserted'], figures_text(r['figures']), f'`{r["test"]}`']
        lines.append('| ' + ' | '.join(c.replace('|', '\\|').replace('\n', ' ') for c in cells) + ' |')
    return '\n'.join(lines)


def render(results: dict[str, dict], document: str) -> str:
    if BEGIN not in document or END not in document:
        msg = f'the document has no {BEGIN} ... {END} markers'
        raise ValueError(msg)
    head, rest = document.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f'{head}{BEGIN}\n{table(results)}\n{END}{tail}'


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('results', type=Path, help='the JSON file RELIABILITY_RESULTS named')
    p.add_argument('--doc', type=Path, default=Path(__file__).resolve().parents[1] / 'RELIABILITY.md')
    return p


def run(args: argparse.Namespace) -> int:
    results = json.loads(args.results.read_text())
    args.doc.write_text(render(results, args.doc.read_text()))
    missing = [k for k in ORDER if k not in results]
    note = f'; missing: {", ".join(missing)}' if missing else ''
    print(f'render_reliability: {len(results)} rows into {args.doc}{note}')
    return 1 if missing else 0


def main(argv: list[str] | None = None) -> int:
    try:
        return run(parser().parse_args(argv))
    except (OSError, ValueError) as err:
        print(f'render_reliability: error: {err}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    raise SystemExit(main())
