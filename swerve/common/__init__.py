"""The floor: plumbing every layer of swerve may import, and which imports no other part of swerve.

`registry` (named, lazily loaded plug-ins), `digest` (hashes of source folders), `provenance` (the
software identity in every result), `jsonio` (strict JSON), `atomic` (files and folders written whole or
not at all) and `toplevel` (the hand-over of a root folder imported under its bare name).
"""
