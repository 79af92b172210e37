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

from .errors import ImdriveError, ParameterError

# libyaml's parser where PyYAML has it (measured: a 2 KB params text in 1.5 ms against 12 ms
# with the pure-Python one; a sweep case parses one params and one scenario text).
_SAFE_LOADER: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_MERGE = "tag:yaml.org,2002:merge"


class DuplicateKeyError(ImdriveError, yaml.YAMLError):
    """A mapping of a YAML text holds a key twice (YAML says keys are unique; PyYAML keeps
    the last one silently)."""


class _UniqueKeyLoader(_SAFE_LOADER):
    """The safe loader (libyaml's parser) that refuses a mapping with a key given twice.

    ``construct_mapping`` is PyYAML's (``SafeConstructor``: merges flattened, then
    ``BaseConstructor``: key, hashable, value) with the check in the same pass. Only the
    keys written in the mapping itself are compared (a ``<<`` merge may be overridden, as
    YAML allows); keys are compared as constructed, so ``1`` and ``1.0`` are one key, as
    they are in the dict."""

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if not isinstance(node, yaml.MappingNode):
            return super().construct_mapping(node, deep=deep)  # raises its error
        own = sum(1 for k, _ in node.value if k.tag != _MERGE)
        self.flatten_mapping(node)  # the merged entries first, then the mapping's own
        first_own = len(node.value) - own
        mapping: dict[Any, Any] = {}
        lines: dict[Any, int] = {}
        for i, (key_node, value_node) in enumerate(node.value):
            key = self.construct_object(key_node, deep=deep)
            try:
                hash(key)
            except TypeError:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping",
                    node.start_mark,
                    "found unhashable key",
                    key_node.start_mark,
                ) from None
            if i >= first_own:
                line = key_node.start_mark.line + 1
                if key in lines:
                    raise DuplicateKeyError(
                        f"duplicate key {key!r} at line {line} (first at line {lines[key]}): "
                        "each key may be given once"
                    )
                lines[key] = line
            mapping[key] = self.construct_object(value_node, deep=deep)
        return mapping


def safe_yaml(text: str) -> Any:
    """``yaml.safe_load`` of ``text`` with libyaml if present, refusing duplicate keys.

    Raises ``yaml.YAMLError`` (:class:`DuplicateKeyError` for a key given twice; also for
    what the constructor raises outside YAML's errors: an integer too long to convert,
    nesting too deep); :func:`yaml_error` gives its one-line text."""
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)
    except (ValueError, OverflowError, RecursionError) as exc:
        raise yaml.YAMLError(f"{type(exc).__name__}: {exc}") from None


def yaml_error(exc: yaml.YAMLError) -> str:
    """The text of a YAML error on one line (PyYAML's spans several)."""
    return " ".join(str(exc).split())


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
    """The file's text (UTF-8); OSError as raised by ``open``, a file that is not UTF-8
    text a :class:`ParameterError` naming it."""
    with open(path, encoding="utf-8") as fh:
        try:
            return fh.read()
        except UnicodeDecodeError as exc:
            raise ParameterError(
                f"{os.fspath(path)}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at "
                f"offset {exc.start}: {exc.reason}); save the file as UTF-8"
            ) from None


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
