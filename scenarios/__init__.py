"""Traffic scenarios around the nonlinear ego, and the `swerve` command line."""
