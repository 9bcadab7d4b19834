"""The ego and how it drives: the nonlinear car, its plans, the following law, the prediction of the others,
the avoidance decision and the ISO-track reference fit. Imports `swerve.scenarios.world` only."""
