"""Every parameter is declared once (core.schema.param); its range check, the shipped YAML and the
README tables all come from that declaration, and the committed files match it."""

from __future__ import annotations

import dataclasses
import math
import re
import shutil
from pathlib import Path

import pytest
import yaml

from unicycle_abc_ros.core.schema import Group, Param, Range, check_ranges, declarations, param
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.parameters import NODES, flatten_defaults, specs_of, timing_config_from_values
from unicycle_abc_ros.parameters.generate import LAYOUTS, check, main, readme_table, yaml_text

ROOT = Path(__file__).resolve().parents[2]


def _classes() -> list[type]:
    """Every dataclass a node's parameters come from, nested groups included, each once."""
    out: list[type] = []

    def visit(cls: type) -> None:
        if cls in out:
            return
        out.append(cls)
        for field in dataclasses.fields(cls):
            default = field.default_factory() if field.default is dataclasses.MISSING else field.default
            if dataclasses.is_dataclass(default):
                visit(type(default))

    for node in NODES.values():
        for cls, _ in node.sources:
            visit(cls)
    return out


CLASSES = _classes()


def _ranged() -> list[tuple[type, str, Param]]:
    """(class, field or 'field.part', declaration) of every range a class declares itself."""
    out = []
    for cls in CLASSES:
        decls = dict(declarations(cls))
        for name, decl in decls.items():
            parent = decls[name.split('.')[0]]
            own = '.' not in name or (isinstance(parent, Group) and bool(parent.parts))  # not a nested config's
            if own and isinstance(decl, Param) and decl.range is not None:
                out.append((cls, name, decl))
    return out


RANGED = _ranged()


def _build(cls: type, name: str, value: object) -> object:
    head, _, part = name.partition('.')
    if part:  # a NamedTuple part (Pose2D)
        default = next(f.default for f in dataclasses.fields(cls) if f.name == head)
        return cls(**{head: default._replace(**{part: value})})
    return cls(**{head: value})


def _ends(rng: Range, whole: bool) -> list[tuple[float, bool, float]]:
    """(bound, whether it is allowed, the nearest value beyond it) for each end of ``rng``."""
    out = []
    for bound, is_open, outward in ((rng.lo, rng.lo_open, -math.inf), (rng.hi, rng.hi_open, math.inf)):
        if math.isinf(bound):
            out.append((bound, not is_open, math.nan))  # nothing lies beyond an infinite end
        elif whole:
            out.append((bound, not is_open, bound + (1 if outward > 0 else -1)))
        else:
            out.append((bound, not is_open, math.nextafter(bound, outward)))
    return out


# --- the committed files are the generated ones ------------------------------------------------------


def test_committed_config_files_and_readme_tables_equal_the_generated_text():
    stale = check(ROOT)
    assert stale == [], f'run: python -m unicycle_abc_ros.parameters --write ({[p.name for p in stale]})'


@pytest.mark.parametrize('node', sorted(LAYOUTS))
def test_generated_yaml_reads_back_as_every_declared_default(node):
    def flat(d, prefix=''):
        out = {}
        for key, val in d.items():
            out.update(flat(val, f'{prefix}{key}.') if isinstance(val, dict) else {prefix + key: val})
        return out

    loaded = flat(yaml.safe_load(yaml_text(node))['/**']['ros__parameters'])
    declared = {s.name: s.default for s in NODES[node].specs()}
    assert loaded == declared
    assert all(type(loaded[k]) is type(v) for k, v in declared.items())  # 1.0 stays a float, 0 an int


def test_readme_table_has_one_row_per_parameter_with_its_range_and_dynamic_flag():
    rows = readme_table('controller').splitlines()[2:]
    assert len(rows) == len(NODES['controller'].specs())
    k1 = next(r for r in rows if r.startswith('| `gains.k1` |'))
    assert '| `1.25` | 1/s | `[1e-6, 100]` | yes |' in k1
    rate = next(r for r in rows if r.startswith('| `rate_hz` |'))
    assert '| no |' in rate  # read-only
    assert all(r.count(' | ') == 5 for r in rows)  # a '|' inside a description is escaped


def test_check_exits_1_on_drift_and_write_repairs_it(tmp_path, capsys):
    shutil.copytree(ROOT / 'config', tmp_path / 'config')
    shutil.copy(ROOT / 'README.md', tmp_path / 'README.md')
    assert main(['--check', '--root', str(tmp_path)]) == 0
    plant = tmp_path / 'config' / 'plant.yaml'
    plant.write_text(plant.read_text().replace('command_timeout: 0.5', 'command_timeout: 0.4'))
    readme = tmp_path / 'README.md'
    readme.write_text(readme.read_text().replace('| `gains.k1` | `1.25` |', '| `gains.k1` | `2.0` |'))
    assert main(['--check', '--root', str(tmp_path)]) == 1
    assert 'plant.yaml' in capsys.readouterr().out
    assert main(['--write', '--root', str(tmp_path)]) == 0
    assert main(['--check', '--root', str(tmp_path)]) == 0
    assert plant.read_text() == (ROOT / 'config' / 'plant.yaml').read_text()


def test_readme_without_the_markers_is_an_error_not_a_silent_pass(tmp_path, capsys):
    shutil.copytree(ROOT / 'config', tmp_path / 'config')
    (tmp_path / 'README.md').write_text('# no tables\n')
    assert main(['--check', '--root', str(tmp_path)]) == 1
    assert 'parameters:controller:begin' in capsys.readouterr().err


# --- every field is declared -------------------------------------------------------------------------


@pytest.mark.parametrize('cls', CLASSES, ids=lambda c: c.__name__)
def test_every_field_of_every_config_has_a_declaration(cls):
    names = {name for name, decl in declarations(cls) if isinstance(decl, Param)}
    assert names == {name for name, _ in flatten_defaults(cls)}


def test_a_field_without_a_declaration_fails_naming_it():
    @dataclasses.dataclass(frozen=True)
    class Undocumented:
        gain: float = param(1.0, range='(0, 1]', doc='declared')
        mystery: float = 1.0

    with pytest.raises(ConfigError, match="Undocumented.mystery: parameter 'mystery' has no description"):
        specs_of(Undocumented)


def test_a_number_without_a_range_or_a_default_outside_it_fails_at_declaration():
    with pytest.raises(ConfigError, match='needs a declared range'):
        param(1.0, doc='a gain')
    with pytest.raises(ConfigError, match=r'default 0.0 must be a number in its range \(0, 1\]'):
        param(0.0, range='(0, 1]', doc='a gain')


# --- every declared range is the check ----------------------------------------------------------------


def test_ranged_declarations_are_found_in_every_class():
    found = {f'{cls.__name__}.{name}' for cls, name, _ in RANGED}
    # a sample from each kind: a plain field, a NamedTuple part, an int, a templated limiter bound, a shell's
    assert {'Gains.k1', 'PlantConfig.initial_pose.theta', 'OdometryConfig.ticks_per_rev'} <= found
    assert {'SpeedLimits.max_acceleration', 'ControllerShell.quaternion_tolerance', 'TimingConfig.step_s'} <= found


@pytest.mark.parametrize(('cls', 'name', 'decl'), RANGED, ids=[f'{c.__name__}.{n}' for c, n, _ in RANGED])
def test_each_bound_is_accepted_or_rejected_as_declared_and_just_outside_is_rejected(cls, name, decl):
    whole = isinstance(decl.default, int)
    leaf = name.rsplit('.', 1)[-1]
    for bound, allowed, beyond in _ends(decl.range, whole):
        if allowed:  # the bound itself passes its range (a rule between fields may still refuse it)
            try:
                _build(cls, name, bound)
            except ConfigError as err:
                assert not re.search(rf'{leaf} must be .* in {_re(decl.range)}', str(err)), err
        else:
            with pytest.raises(ConfigError, match=rf'{leaf} must be .* in {_re(decl.range)}'):
                _build(cls, name, bound)
        if not math.isnan(beyond):
            with pytest.raises(ConfigError, match=rf'{leaf} must be .* in {_re(decl.range)}.*got'):
                _build(cls, name, beyond)
    for bad in (math.nan, True, 'x'):  # not a number of its type
        with pytest.raises(ConfigError, match=leaf):
            _build(cls, name, bad)
    if whole:
        with pytest.raises(ConfigError, match='must be an integer'):
            _build(cls, name, float(decl.default))


def _re(rng: Range) -> str:
    return ''.join('\\' + c if c in '[]().^+' else c for c in str(rng))


def test_the_message_of_a_nested_config_names_its_parameter_path():
    from unicycle_abc_ros.sim.plant_config import OdometryConfig

    with pytest.raises(
        ConfigError, match=r'odometry.latency must be a finite number >= 0 and <= 10, i.e. in \[0, 10\]'
    ):
        OdometryConfig(latency=11.0)


def test_shell_values_are_range_checked_by_the_whole_set_check():
    values = {s.name: s.default for s in NODES['controller'].specs()}
    assert timing_config_from_values(values).step_s == 0.01
    # rclpy lets 0 through its closed descriptor range [0, 1]; the declared (0, 1] does not.
    with pytest.raises(ConfigError, match=r'quaternion_tolerance must be .* in \(0, 1\]'):
        timing_config_from_values(values | {'quaternion_tolerance': 0.0})


@pytest.mark.parametrize('node', sorted(NODES))
def test_ros_range_is_the_declared_one_closed(node):
    decls = {e.name: e.decl for e in NODES[node].entries()}
    for spec in NODES[node].specs():
        rng = decls[spec.name].range
        if rng is None or rng.unbounded:
            assert spec.range is None, spec.name
        else:
            assert spec.range == (rng.lo, rng.hi), spec.name
            assert ('in ' + str(rng) in spec.constraints) == (rng.lo_open or rng.hi_open), spec.name


# --- Range -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize('text', ['(0, 100]', '[1e-6, 100]', '[-inf, 0)', '(0, inf]', '[-pi, pi]', '[0, 2147483647]'])
def test_range_reads_and_prints_as_written(text):
    rng = Range.parse(text)
    assert str(rng) == text and Range.parse(str(rng)) == rng


def test_range_membership_follows_its_brackets():
    rng = Range.parse('(0, 1]')
    assert 0.0 not in rng and 1.0 in rng and 0.5 in rng and math.nan not in rng
    assert math.inf in Range.parse('(0, inf]') and math.inf not in Range.parse('(0, inf)')


@pytest.mark.parametrize('text', ['0, 1', '(1, 0]', '[0; 1]', '(a, 1]'])
def test_a_malformed_range_is_refused(text):
    with pytest.raises((ConfigError, ValueError)):
        Range.parse(text)


def test_check_ranges_reports_the_first_bad_field_with_a_prefix():
    @dataclasses.dataclass(frozen=True)
    class Two:
        a: float = param(1.0, range='[0, 1]', doc='a')
        n: int = param(1, range='[1, 3]', doc='n')

    check_ranges(Two())
    with pytest.raises(ConfigError, match=r'^block\.n must be an integer in \[1, 3\], got 4$'):
        check_ranges(Two(n=4), 'block.')
