"""The tuner: CMA-ES finds known optima, returns only gains within the limits, writes a params file the
controller accepts, and fails or stops cleanly."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from unicycle_abc_ros.cli import tune as cli
from unicycle_abc_ros.core import ControllerConfig, Gains
from unicycle_abc_ros.ros import params
from unicycle_abc_ros.sim import tune as tune_mod
from unicycle_abc_ros.sim.batch import BatchSpec, simulate_batch
from unicycle_abc_ros.sim.plant import PlantConfig
from unicycle_abc_ros.sim.tune import EffortLimits, Scores, TuneProblem, minimise, score
from unicycle_abc_ros.sim.tune_report import PARAMS_FILE

# A short, cheap tuning run of the paper scenario (5 s, 2 starts, 2 plants).
FAST = ['--scenario', 'paper', '--duration', '5', '--starts', '2', '--holdout', '2', '--latency', '0',
        '--radius-error', '0.01', '--popsize', '6', '--budget', '48', '--seed', '3']  # fmt: skip
# Limits that no candidate of a short search reaches (tune refuses to run without any): the search as unconstrained.
LOOSE = ['--max-linear', '1e3', '--max-angular', '1e3', '--max-wheel', '1e5']


def _quadratic(center, bound=None):
    center = np.asarray(center, dtype=float)

    def evaluate(x: np.ndarray) -> Scores:
        f = ((x - center) ** 2).sum(axis=1)
        viol = np.zeros(len(x)) if bound is None else np.maximum(x[:, 0] - bound, 0.0)
        return Scores(f, viol, np.zeros((len(x), 3)))

    return evaluate


def test_cma_loop_finds_the_minimum_of_a_quadratic():
    # f(x) = |x - c|^2 has its only minimum at c; 3 dimensions, 600 evaluations are plenty for CMA-ES.
    c = np.array([0.3, -1.2, 1.5])
    s = minimise(_quadratic(c), np.zeros(3), np.full(3, -6.0), np.full(3, 2.0), sigma0=0.5, budget=600, popsize=10)
    assert np.allclose(s.x, c, atol=1e-3)
    assert s.objective < 1e-5
    assert s.evaluations <= 600 and s.history[-1][1] == s.objective


def test_constrained_quadratic_returns_the_boundary_optimum_and_never_an_infeasible_point():
    # min |x - (1, 1)|^2 subject to x0 <= 0.5: the optimum is (0.5, 1), on the constraint.
    s = minimise(_quadratic([1.0, 1.0], bound=0.5), np.zeros(2), np.full(2, -3.0), np.full(2, 3.0), budget=600)
    assert s.x[0] <= 0.5
    assert np.allclose(s.x, [0.5, 1.0], atol=0.02)


def test_one_gain_kanayama_problem_converges_to_the_computable_optimum():
    # Straight line (omega_r = 0), start x_e = 0.3 m, y_e = theta_e = 0: Kanayama's law keeps y_e = theta_e = 0
    # and gives x_e' = -kx x_e, so IAE = x0 (1 - e^{-kx T}) / kx falls as kx rises. The first command is the
    # largest, u1(0) = v_r + kx x0; with |u1| <= 0.8 m/s the constrained optimum is kx = (0.8 - 0.5) / 0.3 = 1.
    lo, hi = tune_mod.bounds_of(('kx',))
    problem = TuneProblem(
        law='kanayama',
        names=('kx',),
        x0=np.array([-0.5]),
        lower=lo,
        upper=hi,
        controller=ControllerConfig(),
        v_r=0.5,
        omega_r=0.0,
        starts=np.array([[0.3, 0.0, 0.0]]),
        holdout=np.zeros((0, 3)),
        plants=(('nominal', PlantConfig()),),
        limits=EffortLimits(max_linear=0.8),
        duration_s=5.0,
    )
    result = tune_mod.tune(problem, budget=120, popsize=6, sigma0=0.3)
    assert result.gains['kx'] == pytest.approx(1.0, rel=0.01)
    assert result.gains['kx'] <= 1.0 + 1e-9
    assert result.search.peaks[0] <= 0.8


def _flat(mapping, prefix=''):
    out = {}
    for key, val in mapping.items():
        if isinstance(val, dict):
            out.update(_flat(val, f'{prefix}{key}.'))
        else:
            out[prefix + key] = val
    return out


def _tuned_values(path: Path) -> dict:
    return _flat(yaml.safe_load(path.read_text())['/**']['ros__parameters'])


@pytest.fixture(scope='module')
def limited_run(tmp_path_factory):
    """One fast tuning run under tight limits (peak |u1| 0.9, |u2| 0.9, wheel 28): its argv and out dir."""
    out = tmp_path_factory.mktemp('tune')
    argv = [*FAST, '--max-linear', '0.9', '--max-angular', '0.9', '--max-wheel', '28', '--out', str(out)]
    assert cli.main(argv) == 0
    return argv, out


def test_returned_gains_respect_the_limits_when_resimulated(limited_run):
    argv, out = limited_run
    problem, _ = cli.build_problem(cli.parser().parse_args(argv))
    values = _tuned_values(out / PARAMS_FILE)
    # Re-simulate, independently of the tuner's score(): every training start on every plant, unlimited
    # controller (so the peaks are the raw demand), with the gains read back from the file.
    n = len(problem.starts) * len(problem.plants)
    spec = BatchSpec(
        np.full(n, values['gains.k1']),
        np.full(n, values['gains.k2']),
        np.tile(problem.starts, (len(problem.plants), 1)),
        np.full(n, 0.5),
        np.full(n, 0.6),
        gamma_omega=values['gains.gamma_omega'],
        gamma_v=values['gains.gamma_v'],
        duration_s=5.0,
        plant=[pc for _, pc in problem.plants for _ in problem.starts],
    )
    res = simulate_batch(spec)
    assert res.finite.all()
    assert res.peak_abs_v.max() <= 0.9 and res.peak_abs_omega.max() <= 0.9 and res.peak_abs_wheel.max() <= 28.0
    assert (values['limits.max_linear'], values['limits.max_angular'], values['limits.max_wheel']) == (0.9, 0.9, 28.0)
    summary = json.loads((out / 'summary.json').read_text())
    assert math.isfinite(summary['objective_value'])
    assert {'convergence.png', 'estimates.png', 'report.md', 'history.csv'} <= {p.name for p in out.iterdir()}


def test_written_params_file_passes_the_controller_whole_set_validation(limited_run):
    _, out = limited_run
    values = {s.name: s.default for s in params.controller_specs()}
    tuned = _tuned_values(out / PARAMS_FILE)
    assert set(tuned) <= set(values)  # only declared parameter names
    for name, val in tuned.items():  # types the node declares (a double parameter rejects an int)
        assert type(val) is type(values[name]), name
    values.update(tuned)
    config = params.controller_config_from_values(values)
    assert config.gains == Gains(
        tuned['gains.k1'], tuned['gains.k2'], tuned['gains.gamma_omega'], tuned['gains.gamma_v']
    )
    assert config.limits.max_linear == 0.9


@pytest.mark.ros
def test_written_params_file_loads_into_the_controller_node(limited_run, domain_id):
    import rclpy
    from rclpy.context import Context

    from unicycle_abc_ros.ros.controller_node import ControllerNode

    _, out = limited_run
    tuned = _tuned_values(out / PARAMS_FILE)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = ControllerNode(context=ctx, cli_args=['--ros-args', '--params-file', str(out / PARAMS_FILE)])
        try:
            assert node.config.gains.k1 == tuned['gains.k1'] and node.config.gains.gamma_v == tuned['gains.gamma_v']
            assert node.config.limits.max_wheel == 28.0
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


@pytest.mark.parametrize(
    ('argv', 'needle'),
    [
        ([], '--scenario'),
        (['--scenario', 'paper', '--budget', '0'], '--budget'),
        (['--scenario', 'paper', '--max-linear', '-1'], '--max-linear'),
        (['--scenario', 'paper', '--law', 'paper_printed'], '--law'),
        (['--scenario', 'no_such_scenario'], 'no scenario'),
        (['--scenario', 'figure_eight'], 'circle or line'),
        (['--scenario', 'paper', '--base', 'no_such_base'], 'no base profile'),
    ],
    ids=[
        'missing-scenario',
        'budget-0',
        'negative-limit',
        'unsupported-law',
        'unknown-scenario',
        'figure-eight',
        'unknown-base',
    ],
)
def test_bad_options_print_one_line_and_exit_1(argv, needle, capsys, tmp_path):
    assert cli.main([*argv, '--out', str(tmp_path / 'o')]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('tune: error:') and needle in err
    assert 'Traceback' not in err


def test_ctrl_c_keeps_the_best_so_far_and_still_writes_the_outputs(tmp_path, monkeypatch, capsys):
    real = tune_mod.score
    calls = []

    def interrupting(problem, x, starts=None):
        # Call 1 scores the start gains, calls 2-3 are generations 1-2, call 4 is "Ctrl-C" in generation 3;
        # the held-out scoring afterwards (call 5) runs normally.
        calls.append(len(x))
        if len(calls) == 4:
            raise KeyboardInterrupt
        return real(problem, x, starts)

    monkeypatch.setattr(tune_mod, 'score', interrupting)
    out = tmp_path / 'o'
    assert cli.main([*FAST, *LOOSE, '--budget', '600', '--out', str(out)]) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['interrupted'] and summary['generations'] == 2 and summary['evaluations'] == 12
    history = np.loadtxt(out / 'history.csv', delimiter=',', skiprows=1)
    assert summary['objective_value'] == pytest.approx(history[-1, 1])
    assert (out / PARAMS_FILE).is_file()
    assert 'Interrupted (Ctrl-C)' in (out / 'report.md').read_text()
    assert '(interrupted)' in capsys.readouterr().out


def test_best_is_the_best_feasible_candidate_of_the_real_problem(limited_run):
    # score() of the returned gains reproduces the reported objective and peaks (no hidden re-ranking).
    argv, out = limited_run
    problem, _ = cli.build_problem(cli.parser().parse_args(argv))
    summary = json.loads((out / 'summary.json').read_text())
    x = np.log10([summary['gains'][n] for n in problem.names])
    s = score(problem, x[None, :])
    assert s.objective[0] == pytest.approx(summary['objective_value'], rel=1e-9)
    assert s.violation[0] == 0.0
    assert dataclasses.asdict(problem.limits)['max_linear'] == 0.9


# --- Where the limits come from (issue 17): the options, the base, the scenario's effort_limits, else refusal.

PAPER_LIMITS = (0.93, 0.85, 30.0)  # config/scenario_paper.yaml effort_limits: the paper run's own peaks


def _limits_of(argv):
    problem, _ = cli.build_problem(cli.parser().parse_args(argv))
    return problem.limits, problem.limit_sources


@pytest.mark.parametrize(
    ('argv', 'where'),
    [
        (['--scenario', 'line'], "scenario 'line' runs on the ideal base"),
        (['--scenario', 'line', '--base', 'ideal'], "runs on base 'ideal'"),
        (['--scenario', 'line', '--max-accel', '1.0'], 'the ideal base'),  # accelerations are only checked
        (['--scenario', 'paper', '--max-linear', 'inf', '--max-angular', 'inf', '--max-wheel', 'inf'], 'ideal'),
    ],
    ids=['no-limits', 'ideal-base-profile', 'accel-only', 'all-inf'],
)
def test_no_limit_on_any_peak_is_refused_in_one_line_and_writes_nothing(argv, where, capsys, tmp_path):
    out = tmp_path / 'o'
    assert cli.main([*argv, '--duration', '5', '--out', str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('tune: error: ') and 'Traceback' not in err
    assert where in err and 'no limits on |u1|, |u2| or wheel speed' in err
    assert '--base' in err and '--max-linear/--max-angular/--max-wheel' in err and 'effort_limits' in err
    assert not out.exists()


def test_a_max_option_overrides_the_scenario_value_and_the_rest_stay_the_scenarios():
    limits, sources = _limits_of([*FAST, '--max-angular', '1.0'])
    assert (limits.max_linear, limits.max_angular, limits.max_wheel) == (0.93, 1.0, 30.0)
    assert sources['max_angular'] == 'option' and sources['max_linear'] == sources['max_wheel'] == 'scenario'
    limits, sources = _limits_of([*FAST, '--max-accel-linear', '2.0', '--max-angular-accel', '3.0'])
    assert (limits.max_accel_linear, limits.max_accel_angular) == (2.0, 3.0)  # old and new spellings
    assert (limits.max_linear, limits.max_angular, limits.max_wheel) == PAPER_LIMITS


def test_a_base_with_limits_takes_precedence_over_the_scenarios_effort_limits():
    limits, sources = _limits_of([*FAST, '--base', 'turtlebot3_burger'])
    assert limits.max_linear == 0.22 and limits.max_angular == 2.84  # the Burger's, not the paper's 0.93, 0.85
    assert sources['max_linear'] == sources['max_angular'] == 'base'


def test_an_invalid_effort_limits_entry_is_one_line_and_exit_1(capsys, tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text(
        'name: bad\nreference: {kind: circle, v_r: 0.5, omega_r: 0.6}\ninitial_error: [0.5, 0.4, 0.5]\n'
        'effort_limits: {max_linear: -0.5}\n'
    )
    assert cli.main(['--scenario', str(path), '--out', str(tmp_path / 'o')]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'effort_limits.max_linear must be a number > 0' in err
    assert 'Traceback' not in err and not (tmp_path / 'o').exists()


@pytest.fixture(scope='module')
def stated_run(tmp_path_factory):
    """`tune --scenario paper` with no --max-* option (fast settings): the scenario's stated limits."""
    out = tmp_path_factory.mktemp('tune_stated')
    assert cli.main([*FAST, '--out', str(out)]) == 0
    return out


def test_the_paper_scenario_is_tuned_within_its_stated_limits(stated_run):
    summary = json.loads((stated_run / 'summary.json').read_text())
    lim = summary['limits']
    assert (lim['max_linear'], lim['max_angular'], lim['max_wheel']) == PAPER_LIMITS
    assert {summary['limit_sources'][k] for k in ('max_linear', 'max_angular', 'max_wheel')} == {'scenario'}
    assert all(p <= m for p, m in zip(summary['peaks'], PAPER_LIMITS, strict=True))  # worst training peak
    report = (stated_run / 'report.md').read_text()
    assert "peak |u1| <= 0.93 m/s (scenario's effort_limits)" in report
    assert "peak |u2| <= 0.85 rad/s (scenario's effort_limits)" in report
    assert "peak wheel <= 30 rad/s (scenario's effort_limits)" in report
    tuned = _tuned_values(stated_run / PARAMS_FILE)
    assert (tuned['limits.max_linear'], tuned['limits.max_angular'], tuned['limits.max_wheel']) == PAPER_LIMITS


def test_feasible_means_every_peak_at_or_below_its_limit_exactly():
    # A peak one ulp over its limit is infeasible, however peak / limit rounds; one at the limit is feasible.
    lo, hi = tune_mod.bounds_of(('kx',))
    problem = TuneProblem(
        law='kanayama', names=('kx',), x0=np.array([0.0]), lower=lo, upper=hi, controller=ControllerConfig(),
        v_r=0.5, omega_r=0.0, starts=np.array([[0.3, 0.0, 0.0]]), holdout=np.zeros((0, 3)),
        plants=(('nominal', PlantConfig()),), duration_s=1.0,
    )  # fmt: skip
    peak = score(problem, problem.x0[None, :]).peaks[0, 0]
    at = dataclasses.replace(problem, limits=EffortLimits(max_linear=float(peak)))
    below = dataclasses.replace(problem, limits=EffortLimits(max_linear=float(np.nextafter(peak, 0.0))))
    assert score(at, problem.x0[None, :]).violation[0] == 0.0
    assert score(below, problem.x0[None, :]).violation[0] > 0.0


def test_gains_over_an_acceleration_limit_are_rejected_and_no_parameter_file_is_written(tmp_path, capsys):
    # Accelerations are checked on the result, not searched: a best candidate over the limit is not returned.
    out = tmp_path / 'o'
    assert cli.main([*FAST, '--max-accel', '0.01', '--out', str(out)]) == 1
    err = capsys.readouterr().err.splitlines()[-1]
    assert err.startswith('tune: best gains rejected, |du1/dt|') and '> 0.01' in err
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['accel'][0] > 0.01 and summary['accel_over']
    assert not (out / PARAMS_FILE).exists()
    assert '**Rejected**' in (out / 'report.md').read_text()
