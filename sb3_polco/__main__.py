import sys

from sb3_polco.cli.main import main

sys.exit(main())
