"""``python -m drake_tt`` is the ``drake-tt`` command."""

import sys

from drake_tt.app.cli import main

sys.exit(main())
