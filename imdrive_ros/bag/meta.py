"""The text files of a bag folder, read strictly: ``metadata.yaml`` (rosbag2) and
``imdrive.yaml``, and the cross-check of the copies of the run's texts.

Every malformed field is a :class:`BagError` of one line naming the file, the key and what
was expected. ``imdrive.params`` / ``imdrive.scenario`` (also spelled ``params`` /
``scenario``) must be strings wherever they appear. They are stored up to four times —
``metadata.yaml`` ``custom_data``, ``imdrive.yaml``, the MCAP metadata record ``imdrive``
and the ``custom_data`` inside the ``rosbag2`` metadata record — and no CRC covers the two
text files, so :func:`agreed_texts` refuses copies that differ, naming them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import BagError

TEXT_KEYS = {
    "imdrive.params": "imdrive.params",
    "params": "imdrive.params",
    "imdrive.scenario": "imdrive.scenario",
    "scenario": "imdrive.scenario",
}
_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _kind(v: object) -> str:
    return {dict: "a mapping", list: "a list", str: "a string", type(None): "empty"}.get(
        type(v), f"{type(v).__name__} {v!r:.40}"
    )


def load_yaml_file(path: Path) -> Any:
    """A YAML file's document; not UTF-8 or not YAML is a one-line BagError."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise BagError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        text = raw.decode("utf8")
    except UnicodeDecodeError as exc:
        raise BagError(
            f"{path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})"
        ) from None
    return parse_yaml(text, str(path))


def parse_yaml(text: str, where: str) -> Any:
    """A YAML document; not YAML is a one-line BagError naming ``where``."""
    try:
        return yaml.load(text, Loader=_Loader)
    except Exception as exc:  # noqa: BLE001 - YAMLError, or a constructor's ValueError
        mark = getattr(exc, "problem_mark", None)
        line = f" at line {mark.line + 1}" if mark is not None else ""
        why = getattr(exc, "problem", None) or type(exc).__name__
        raise BagError(f"{where}: not valid YAML ({why}{line})") from None


def texts_in(mapping: object, where: str) -> dict[str, str]:
    """``imdrive.params`` / ``imdrive.scenario`` of a custom_data-like mapping (None: none).
    A value that is not a string is a BagError naming ``where`` and the key."""
    if mapping is None:
        return {}
    if not isinstance(mapping, dict):
        raise BagError(f"{where} is {_kind(mapping)}, expected a mapping of strings")
    out: dict[str, str] = {}
    for key, name in TEXT_KEYS.items():
        if key in mapping:
            v = mapping[key]
            if not isinstance(v, str):
                raise BagError(
                    f"{where}: {key} is {_kind(v)}, expected a string (the YAML text of the "
                    f"{'parameters' if name == 'imdrive.params' else 'scenario'})"
                )
            out.setdefault(name, v)
    return out


def texts_from(mapping: object) -> tuple[str | None, str | None]:
    """(params, scenario) of a mapping, leniently (values that are not strings ignored)."""
    m = mapping if isinstance(mapping, dict) else {}
    p = next((m[k] for k in ("imdrive.params", "params") if isinstance(m.get(k), str)), None)
    s = next((m[k] for k in ("imdrive.scenario", "scenario") if isinstance(m.get(k), str)), None)
    return p, s


@dataclass
class BagMetadata:
    """What ``metadata.yaml`` says (None: the field is absent, so it is not checked)."""

    path: Path
    texts: dict[str, str] = field(default_factory=dict)
    storage: str | None = None
    files: list[str] | None = None  # relative_file_paths
    message_count: int | None = None
    topic_counts: dict[str, int] | None = None  # summed over entries of one name; None: none
    topic_types: dict[str, list[str]] | None = None


def _int(v: object, where: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise BagError(f"{where} is {_kind(v)}, expected an integer >= 0")
    return v


def load_metadata(path: Path) -> BagMetadata:
    """Read and check ``metadata.yaml`` (rosbag2): every field used is validated."""
    doc = load_yaml_file(path)
    if not isinstance(doc, dict) or "rosbag2_bagfile_information" not in doc:
        raise BagError(
            f"{path}: no rosbag2_bagfile_information mapping at the top (found {_kind(doc)})"
        )
    info = doc["rosbag2_bagfile_information"]
    if not isinstance(info, dict):
        raise BagError(f"{path}: rosbag2_bagfile_information is {_kind(info)}, expected a mapping")
    m = BagMetadata(path)
    m.texts = texts_in(info.get("custom_data"), f"{path}: custom_data")
    if "storage_identifier" in info:
        m.storage = info["storage_identifier"]
        if m.storage != "mcap":
            raise BagError(
                f"{path}: storage_identifier is {_kind(m.storage)}, expected 'mcap' "
                "(only MCAP bags are read)"
            )
    if info.get("relative_file_paths") is not None:
        files = info["relative_file_paths"]
        if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
            raise BagError(
                f"{path}: relative_file_paths is {_kind(files)}, expected a list of file names"
            )
        m.files = files
    if info.get("message_count") is not None:
        m.message_count = _int(info["message_count"], f"{path}: message_count")
    twc = info.get("topics_with_message_count")
    if twc:  # absent or empty (bags written by hand elsewhere): per-topic counts not checked
        if not isinstance(twc, list):
            raise BagError(f"{path}: topics_with_message_count is {_kind(twc)}, expected a list")
        m.topic_counts, m.topic_types = {}, {}
        for i, t in enumerate(twc):
            where = f"{path}: topics_with_message_count[{i}]"
            tm = t.get("topic_metadata") if isinstance(t, dict) else None
            if not isinstance(tm, dict):
                raise BagError(f"{where}.topic_metadata is {_kind(tm)}, expected a mapping")
            name, typ = tm.get("name"), tm.get("type")
            if not isinstance(name, str) or not isinstance(typ, str):
                bad = "name" if not isinstance(name, str) else "type"
                raise BagError(
                    f"{where}.topic_metadata.{bad} is {_kind(tm.get(bad))}, expected a string"
                )
            n = _int(t.get("message_count"), f"{where}.message_count")
            m.topic_counts[name] = m.topic_counts.get(name, 0) + n
            m.topic_types.setdefault(name, []).append(typ)
    return m


def load_imdrive_yaml(path: Path) -> dict[str, str] | None:
    """The texts of ``imdrive.yaml`` (None if the file is absent)."""
    if not path.is_file():
        return None
    doc = load_yaml_file(path)
    if doc is None:
        return {}
    return texts_in(doc, str(path))


def _first_difference(a: str, b: str) -> str:
    la, lb = a.splitlines(), b.splitlines()
    for i, (x, y) in enumerate(zip(la, lb)):
        if x != y:
            return f"line {i + 1}: {x.strip()!r:.50} vs {y.strip()!r:.50}"
    return f"{len(la)} vs {len(lb)} lines" if len(la) != len(lb) else "trailing characters"


def agreed_texts(bag: Path, copies: list[tuple[str, dict[str, str]]]) -> tuple[dict, list[str]]:
    """The texts all ``copies`` (label, texts) agree on, and the labels of the copies of
    ``imdrive.params``; copies that differ are a BagError naming both."""
    out: dict[str, str] = {}
    source: dict[str, str] = {}
    for label, texts in copies:
        for key, text in texts.items():
            if key not in out:
                out[key], source[key] = text, label
            elif out[key] != text:
                raise BagError(
                    f"{bag}: {key} differs between {source[key]} and {label} "
                    f"({_first_difference(out[key], text)}): the copies disagree, refusing "
                    "to guess which is right"
                )
    return out, [label for label, t in copies if "imdrive.params" in t]
