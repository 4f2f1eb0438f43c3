"""``python -m visual_tracking.demo``: run ``vt-demo``."""

import sys

from visual_tracking.demo.run import main

if __name__ == '__main__':
    sys.exit(main())
