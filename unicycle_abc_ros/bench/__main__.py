"""``python -m unicycle_abc_ros.bench [--smoke] [--out BENCHMARKS.md] [--only SECTION ...]``."""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from unicycle_abc_ros.bench.stats import Figure

SECTIONS = ('law', 'sim', 'loop', 'recorder', 'analysis')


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
    if name == 'recorder':
        from unicycle_abc_ros.bench.recorder import bench_recorder

        return bench_recorder(smoke)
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


def render(figs: dict[str, list[Figure]], cmd: str, elapsed: float, notes: dict[str, str]) -> str:
    rev = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True, check=False).stdout.strip()
    out = [
        '# Benchmarks',
        '',
        f'- Machine: {machine()}',
        f'- Command: `{cmd}` ({elapsed:.0f} s), commit `{rev or "?"}`, {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC',
        '- Each figure: median [interquartile range] over repeated rounds. Each baseline was measured in the same',
        '  run, interleaved with the figure where possible, so the ratio is what counts on a noisy shared machine.',
        '',
    ]
    for name, rows in figs.items():
        out += [f'## {name}', '', '| figure | value | baseline | baseline value | ratio | target | met |', '|---|---|---|---|---|---|---|']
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
    t0 = time.perf_counter()
    figs: dict[str, list[Figure]] = {}
    for name in args.only:
        print(f'[bench] {name} ...', file=sys.stderr, flush=True)
        figs[name] = _section(name, args.smoke)
        for f in figs[name]:
            print(f'  {f.name}: {f.value.text()}' + (f'  (ratio {f.ratio:.3g})' if f.ratio else ''), file=sys.stderr)
    cmd = 'make bench' if not args.smoke else 'python -m unicycle_abc_ros.bench --smoke'
    text = render(figs, cmd, time.perf_counter() - t0, notes)
    if args.out:
        args.out.write_text(text + '\n')
    else:
        print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
