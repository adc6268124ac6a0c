import sys

from sb3_polco.zoo.launcher import main

sys.exit(main())
