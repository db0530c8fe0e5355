"""python -m insfusion: the command line (insfusion.cli), e.g. `python -m insfusion --cmake-dir`."""
import sys

from .cli import main

sys.exit(main())
