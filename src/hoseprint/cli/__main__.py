"""``python -m hoseprint.cli``."""

import sys

from hoseprint.cli import main

sys.exit(main())
