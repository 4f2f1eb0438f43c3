"""Where the shipped configuration files are, in a source tree and when installed."""

from __future__ import annotations

from pathlib import Path
import sys


def config_file(name: str) -> Path:
    """
    Path of ``config/NAME`` shipped with the package.

    Looked up next to the source tree first (running from a clone), then in the share folder
    that ``pip install`` / ``colcon build`` fill (``<prefix>/share/visual_tracking/config``).
    Raises ``FileNotFoundError`` naming the places tried.
    """
    candidates = [Path(__file__).resolve().parents[1] / 'config' / name,
                  Path(sys.prefix) / 'share' / 'visual_tracking' / 'config' / name]
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('visual_tracking')) / 'config' / name)
    except (ImportError, LookupError, OSError):
        pass
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f'config file {name!r} not found in: '
                            + ', '.join(str(candidate) for candidate in candidates))
