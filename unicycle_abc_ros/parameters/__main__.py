"""``python -m unicycle_abc_ros.parameters --write | --check``: see :mod:`.generate`."""

import sys

from unicycle_abc_ros.parameters.generate import main

if __name__ == '__main__':  # importing it (a walk over the package) runs nothing
    sys.exit(main())
