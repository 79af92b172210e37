"""``python -m imdrive_ros.analysis.sweep SPEC --out DIR ...`` (= ``imdrive sweep``)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
