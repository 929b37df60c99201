"""Where the package's shipped config lives, in a source checkout and in a colcon install."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ['config_dir', 'config_file']

_PKG = 'unicycle_abc_ros'


def config_dir() -> Path:
    """The ``config/`` directory: $UNICYCLE_ABC_CONFIG_DIR, the ament share dir, or the checkout."""
    env = os.environ.get('UNICYCLE_ABC_CONFIG_DIR')
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    candidates = [here.parents[1] / 'config']  # source checkout / editable install
    # colcon install: <prefix>/lib/pythonX.Y/site-packages/unicycle_abc_ros -> <prefix>/share/...
    candidates += [p / 'share' / _PKG / 'config' for p in here.parents[2:6]]
    for cand in candidates:
        if (cand / 'fastdds_localhost.xml').is_file():
            return cand
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(_PKG)) / 'config'
    except Exception:  # noqa: BLE001 - ament index absent or package not registered
        return candidates[0]


def config_file(name: str) -> Path:
    return config_dir() / name
