"""The core's only contact with the file system: where the configuration files are, and
reading one of them as text.

Everything else in the core works on text and values: :func:`.params.parse_params_text`
and :func:`.scenario.parse_scenario` parse text; :func:`.params.load_params`,
:func:`.params.read_params_file` and :func:`.scenario.load_scenario` read the files they
are given through the functions here. (numba also caches compiled kernels on disk, beside
the sources or in ``NUMBA_CACHE_DIR``.)
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import yaml

from .errors import ParameterError

# libyaml's parser where PyYAML has it (measured: a 2 KB params text in 1.5 ms against 12 ms
# with the pure-Python one; a sweep case parses one params and one scenario text).
_SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def safe_yaml(text: str) -> Any:
    """``yaml.safe_load`` of ``text`` (raises ``yaml.YAMLError``), with libyaml if present."""
    return yaml.load(text, Loader=_SAFE_LOADER)


PathLike = str | os.PathLike[str]


def default_config_dir() -> Path:
    """$IMDRIVE_CONFIG_DIR, else the repository's config/, else an installed share dir.

    Installed (pip or colcon) the files sit in ``<prefix>/share/imdrive_ros/config``; the
    prefix is found by walking up from this file (colcon: ``install/imdrive_ros``), so the
    core needs no ament index.
    """
    env = os.environ.get("IMDRIVE_CONFIG_DIR")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    tried = [here.parents[2] / "config"]
    tried += [d / "share" / "imdrive_ros" / "config" for d in here.parents[2:7]]
    tried.append(Path(sys.prefix) / "share" / "imdrive_ros" / "config")
    for p in tried:
        if (p / "seed_motor.yaml").is_file():
            return p
    raise ParameterError(
        f"config_dir = (not found; tried {', '.join(map(str, tried))}): set IMDRIVE_CONFIG_DIR"
    )


def read_text(path: PathLike) -> str:
    """The file's text (UTF-8); OSError as raised by ``open``."""
    with open(path, encoding="utf-8") as fh:
        return fh.read()


def list_scenarios(config_dir: PathLike | None = None) -> list[str]:
    """Ids (file stems) of the scenario files in ``<config_dir>/scenarios``."""
    d = Path(config_dir if config_dir is not None else default_config_dir()) / "scenarios"
    return sorted((p.stem for p in d.glob("*.yaml")), key=str.lower) if d.is_dir() else []


def scenario_path(name_or_path: PathLike, config_dir: PathLike | None = None) -> Path:
    """The file of a scenario id ("S1", "s5a": case-insensitive, looked up in
    ``<config_dir>/scenarios``) or the path itself when it is one."""
    s = str(name_or_path)
    p = Path(s)
    if (
        isinstance(name_or_path, Path)
        or p.suffix in (".yaml", ".yml")
        or os.sep in s
        or "/" in s
        or p.is_file()
    ):
        return p
    cdir = Path(config_dir if config_dir is not None else default_config_dir())
    ids = list_scenarios(cdir)
    match = [i for i in ids if i.lower() == s.lower()]
    if not match:
        raise ParameterError(
            f"scenario = {s!r}: unknown id; available in {cdir / 'scenarios'}: "
            f"{', '.join(ids) or '(none)'}"
        )
    return cdir / "scenarios" / f"{match[0]}.yaml"
