"""``python -m unicycle_abc_ros.bench [--smoke] [--out BENCHMARKS.md] [--only SECTION ...]``.

With ``--only`` and an existing ``--out`` file, the sections measured now replace theirs in that file
and every other section is kept as it was (``make bench ONLY=loop``); each section carries a line
saying by which command, at which commit and when it was measured.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from unicycle_abc_ros.bench.stats import Figure

SECTIONS = ('law', 'sim', 'loop', 'fleet', 'recorder', 'analysis', 'tune')


def _section(name: str, smoke: bool) -> list[Figure]:
    if name == 'law':
        from unicycle_abc_ros.bench.law_sim import bench_law

        return bench_law(smoke)
    if name == 'sim':
        from unicycle_abc_ros.bench.law_sim import bench_sim

        return bench_sim(smoke)
    if name == 'loop':
        from unicycle_abc_ros.bench.loop import bench_loop

        return bench_loop(smoke)
    if name == 'fleet':
        from unicycle_abc_ros.bench.fleet import bench_fleet

        return bench_fleet(smoke)
    if name == 'recorder':
        from unicycle_abc_ros.bench.recorder import bench_recorder

        return bench_recorder(smoke)
    if name == 'tune':
        from unicycle_abc_ros.bench.tune import bench_tune

        return bench_tune(smoke)
    from unicycle_abc_ros.bench.analysis import bench_analysis

    return bench_analysis(smoke)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    mem = ''
    try:
        kb = int(Path('/proc/meminfo').read_text().split()[1])
        mem = f', {kb / 2**20:.0f} GiB RAM'
    except (OSError, ValueError, IndexError):
        pass
    return f'{os.cpu_count()} cores ({cpu}){mem}, {platform.system()} {platform.release()}, Python {platform.python_version()}'


def _fmt(x: float) -> str:
    return f'{x:.3g}'


def revision(exclude: Path | None = None) -> str:
    """The short commit of HEAD, with ``+ uncommitted changes`` when tracked files (but ``exclude``) differ."""
    rev = subprocess.run(
        ['git', 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True, check=False
    ).stdout.strip()
    spec = ['.'] + ([f':(exclude){exclude}'] if exclude else [])
    dirty = subprocess.run(
        ['git', 'status', '--porcelain', '--untracked-files=no', '--', *spec],
        capture_output=True,
        text=True,
        check=False,
    ).stdout.strip()
    return f'`{rev or "?"}`' + (' + uncommitted changes' if rev and dirty else '')


MEASURED = '_Measured:'


def measured_line(cmd: str, elapsed: float, rev: str, when: datetime) -> str:
    return f'{MEASURED} `{cmd}` ({elapsed:.0f} s for this section), commit {rev}, {when:%Y-%m-%d %H:%M} UTC._'


def render(
    figs: dict[str, list[Figure]],
    cmd: str,
    elapsed: float | dict[str, float],
    notes: dict[str, str],
    rev: str | None = None,
) -> str:
    """The Markdown of ``figs``; ``elapsed`` is the whole run [s] or per section."""
    rev = rev if rev is not None else revision()
    now = datetime.now(UTC)
    out = [
        '# Benchmarks',
        '',
        f'- Machine: {machine()}',
        '- Command: `make bench` measures every section (about 5 minutes); `make bench ONLY=loop` re-measures',
        '  one section and keeps the others as they were. Under each heading: which command, commit and date.',
        '- Each figure: median [interquartile range] over repeated rounds. Each baseline was measured in the same',
        '  run, interleaved with the figure where possible, so the ratio is what counts on a noisy shared machine.',
        '',
    ]
    for name, rows in figs.items():
        spent = elapsed.get(name, 0.0) if isinstance(elapsed, dict) else elapsed
        out += [f'## {name}', '', measured_line(cmd, spent, rev, now), '']
        out += [
            '| figure | value | baseline | baseline value | ratio | target | met |',
            '|---|---|---|---|---|---|---|',
        ]
        for f in rows:
            ratio = '' if f.ratio is None else f'{f.ratio:.3g}'
            met = '' if f.met is None else ('yes' if f.met else '**no**')
            base = f.baseline.text() if f.baseline else ''
            out.append(f'| {f.name} | {f.value.text()} | {f.baseline_name} | {base} | {ratio} | {f.target} | {met} |')
        notes_here = [f.note for f in rows if f.note]
        if notes_here or name in notes:
            out.append('')
            out += [f'- {n}' for n in notes_here]
            if name in notes:
                out.append(notes[name])
        out.append('')
    return '\n'.join(out)


def split_sections(text: str) -> tuple[list[str], dict[str, str]]:
    """(header lines, section name -> its Markdown from its ``## `` heading on) of a rendered file."""
    header: list[str] = []
    sections: dict[str, list[str]] = {}
    current: list[str] = header
    for line in text.splitlines():
        if line.startswith('## '):
            current = sections.setdefault(line[3:].strip(), [])
        current.append(line)
    return header, {k: '\n'.join(v).rstrip('\n') + '\n' for k, v in sections.items()}


def merge(old: str, new: str) -> str:
    """``new``'s header and sections, and the sections of ``old`` that ``new`` lacks, in SECTIONS order.

    A kept section from a file written before sections said when they were measured gets that line
    from the old header's ``- Command:`` line.
    """
    old_header, old_sections = split_sections(old)
    new_header, new_sections = split_sections(new)
    legacy = next((ln for ln in old_header if ln.startswith('- Command:')), '')
    m = re.match(r'- Command: (`[^`]*`) \(([0-9.]+) s\), commit (`[^`]*`), (.*)$', legacy)
    kept = {}
    for name, body in old_sections.items():
        if name in new_sections:
            continue
        if MEASURED not in body.split('|', 1)[0] and m:
            cmd, spent, rev, when = m.groups()
            stamp = f'{MEASURED} {cmd} ({spent} s for the whole run), commit {rev}, {when}._'
            heading, rest = body.split('\n', 1)
            body = f'{heading}\n\n{stamp}\n{rest}'
        kept[name] = body
    merged = {**kept, **new_sections}
    order = [n for n in SECTIONS if n in merged] + [n for n in merged if n not in SECTIONS]
    return '\n'.join(new_header).rstrip('\n') + '\n\n' + '\n'.join(merged[n] for n in order)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='bench', description=__doc__)
    p.add_argument('--smoke', action='store_true', help='tiny sizes: checks the code runs, measures nothing')
    p.add_argument('--out', type=Path, help='write the Markdown here (default: print only)')
    p.add_argument('--only', nargs='+', choices=SECTIONS, default=list(SECTIONS))
    p.add_argument('--notes', type=Path, help='Markdown file of per-section notes ("## section" headings)')
    args = p.parse_args(argv)
    notes: dict[str, str] = {}
    if args.notes and args.notes.is_file():
        current = None
        for line in args.notes.read_text().splitlines():
            if line.startswith('## '):
                current = line[3:].strip()
                notes[current] = ''
            elif current:
                notes[current] += line + '\n'
    figs: dict[str, list[Figure]] = {}
    elapsed: dict[str, float] = {}
    for name in args.only:
        print(f'[bench] {name} ...', file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        figs[name] = _section(name, args.smoke)
        elapsed[name] = time.perf_counter() - t0
        for f in figs[name]:
            print(f'  {f.name}: {f.value.text()}' + (f'  (ratio {f.ratio:.3g})' if f.ratio else ''), file=sys.stderr)
    subset = [n for n in SECTIONS if n in args.only] != list(SECTIONS)
    if args.smoke:
        cmd = 'python -m unicycle_abc_ros.bench --smoke'
    else:
        cmd = (
            'make bench'
            + (f' ONLY="{" ".join(args.only)}"' if len(args.only) > 1 else f' ONLY={args.only[0]}') * subset
        )
    text = render(figs, cmd, elapsed, notes, revision(args.out))
    if args.out:
        if subset and args.out.is_file():
            text = merge(args.out.read_text(), text)
        args.out.write_text(text.rstrip('\n') + '\n')
    else:
        print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
