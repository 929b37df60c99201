"""The soak driver for a few seconds, and the RELIABILITY.md section it writes beside the reliability table."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.mark.ros
def test_soak_driver_runs_the_loop_checks_the_bag_and_writes_its_section(tmp_path):
    from unicycle_abc_ros.bench import soak

    out = tmp_path / 'RELIABILITY.md'
    out.write_text('# R\n\n<!-- reliability-table:begin -->\nkept\n<!-- reliability-table:end -->\n')
    # A few seconds, so that it cannot rot; the intrusion's accounting is proven in test_record_publishers.py.
    code = soak.main(
        [
            '--minutes',
            '0.06',
            '--intrude-at-s',
            '0.5',
            '--intrude-for-s',
            '1.5',
            '--sample-s',
            '1',
            '--out',
            str(out),
            '--work',
            str(tmp_path / 'work'),
        ]
    )
    text = out.read_text()
    assert code == 0, text
    assert 'kept' in text and text.count(soak.BEGIN) == 1 and text.count(soak.END) == 1
    section = text.split(soak.BEGIN)[1].split(soak.END)[0]
    assert 'lost 0' in section and 'intrusion' in section and 'RSS' in section


def test_render_reliability_leaves_the_soak_section_alone():
    import importlib.util

    tool = Path(__file__).resolve().parents[2] / 'tools/render_reliability.py'
    spec = importlib.util.spec_from_file_location('render_reliability', tool)
    render = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(render)
    from unicycle_abc_ros.bench.soak import BEGIN, END

    soak = f'{BEGIN}\nsoak figures\n{END}\n'
    doc = f'# R\n{render.BEGIN}\nold\n{render.END}\n\n## Soak\n{soak}'
    assert render.render({}, doc).endswith(f'{render.END}\n\n## Soak\n{soak}')


def test_write_section_replaces_only_its_own_text(tmp_path):
    from unicycle_abc_ros.bench.soak import BEGIN, END, write_section

    doc = tmp_path / 'R.md'
    doc.write_text('# R\n\n<!-- reliability-table:begin -->\nt\n<!-- reliability-table:end -->\n')
    write_section(doc, ['first'])
    write_section(doc, ['second'])
    text = doc.read_text()
    assert text.count(BEGIN) == 1 and 'first' not in text and f'{BEGIN}\nsecond\n{END}' in text
    assert '<!-- reliability-table:begin -->\nt\n<!-- reliability-table:end -->' in text
