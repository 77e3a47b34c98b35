import sys

from warpvdw.cli import main

sys.exit(main())
