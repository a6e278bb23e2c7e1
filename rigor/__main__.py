import sys

from rigor.cli import main

sys.exit(main())
