import sys

from sb3_polco.cli import main

sys.exit(main())
