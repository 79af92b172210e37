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

from .errors import BagError
from .meta import texts_from
from .reader import BagData, FileReport, Integrity, TopicData, read_bag
from .writer import BagWriter, Qos, Topic

__all__ = [
    "BagData",
    "BagError",
    "BagWriter",
    "FileReport",
    "Integrity",
    "Qos",
    "Topic",
    "TopicData",
    "read_bag",
    "texts_from",
]
