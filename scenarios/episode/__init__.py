"""One episode: the loop that steps an engine and the ego together, its metrics and verdict, its record,
video overlay and summary plot, and the gymnasium env built on it. Imports world, drive and engines."""
