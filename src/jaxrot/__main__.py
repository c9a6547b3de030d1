"""`python -m jaxrot`: the jaxrot command line (see `jaxrot --help`)."""

import sys

from ._tools._cli import main

if __name__ == "__main__":
    sys.exit(main())
