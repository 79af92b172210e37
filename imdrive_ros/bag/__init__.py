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
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # what the loader below gives, for the type checker
    from .errors import BagError as BagError
    from .meta import texts_from as texts_from
    from .reader import BagData as BagData
    from .reader import FileReport as FileReport
    from .reader import Integrity as Integrity
    from .reader import TopicData as TopicData
    from .reader import read_bag as read_bag
    from .writer import BagWriter as BagWriter
    from .writer import Qos as Qos
    from .writer import Topic as Topic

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


def __getattr__(name: str) -> object:  # PEP 562
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
