"""Moved to :mod:`imdrive_ros.bag.reindex`; this module only keeps ``cli.py``'s import
working until ``cli.py`` takes the ``imdrive bag`` commands from :mod:`imdrive_ros.bag.cli`
(then delete it)."""

from .bag.reindex import format_reindex, reindex

__all__ = ["format_reindex", "reindex"]
