"""Bag I/O for the rosbag2 contract of docs/design.md §7.4: pure Python, no rclpy.

* :mod:`.writer` — :class:`BagWriter`: rosbag2 v9 folder, one MCAP file (zstd chunks, chunk,
  data-section and summary CRCs), per message or a whole run of fixed-layout messages at
  once (numpy);
* :mod:`.reader` — :func:`read_bag`: verified read (framing, CRCs, counts against the
  statistics and metadata.yaml, the copies of the texts), a vectorised fast path for what
  it can prove and the ``mcap`` package's parser for the rest;
* :mod:`.mcapio` — the MCAP records, chunk builder, file writer and scan;
* :mod:`.meta` — metadata.yaml and imdrive.yaml, strictly;
* :mod:`.reindex` — recovery of a killed recording; :mod:`.info` — ``imdrive bag info``;
  :mod:`.cli` — the ``imdrive bag`` commands.

The CDR payloads are packed and unpacked in :mod:`imdrive_ros.wire`.
"""

import importlib

# Loaded on first use (PEP 562), so that ``imdrive --help`` and ``imdrive bag --help``,
# which import :mod:`.cli`, do not load numpy and the readers (0.07 s against 0.33 s here).
_EXPORTS = {
    "BagError": ".errors",
    "texts_from": ".meta",
    "BagData": ".reader",
    "FileReport": ".reader",
    "Integrity": ".reader",
    "TopicData": ".reader",
    "read_bag": ".reader",
    "BagWriter": ".writer",
    "Qos": ".writer",
    "Topic": ".writer",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
