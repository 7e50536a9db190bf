import sys

from tercap_drake.cli import main

sys.exit(main())
