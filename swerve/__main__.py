"""`python -m swerve ...` is the `swerve` command."""

import sys

from swerve.cli import main

sys.exit(main())
