"""The test suite around episodes: campaigns, the Dask sweep and its results store, the report, the
controllers' shoot-out, `swerve test` and its JUnit file. The top room of `swerve.scenarios`."""
