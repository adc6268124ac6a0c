"""``python -m sb3_polco.reproduce TABLE ...`` (the same as ``polco reproduce TABLE ...``)."""

import sys

from sb3_polco.reproduce.commands import main

if __name__ == "__main__":
    sys.exit(main())
