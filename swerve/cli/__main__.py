"""`python -m swerve.cli ...` is the `swerve` command."""

import sys

from swerve.cli import main

sys.exit(main())
