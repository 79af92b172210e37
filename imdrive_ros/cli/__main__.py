"""``python -m imdrive_ros.cli``: the same as the ``imdrive`` console script."""

import sys

from . import main

sys.exit(main())
