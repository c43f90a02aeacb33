"""``python -m fsigc.cli``: the ``fsigc`` command."""

import sys

from fsigc.cli import main

sys.exit(main())
