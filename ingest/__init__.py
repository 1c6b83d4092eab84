"""Footage: camera back-ends, synchronization, recording, takes, background subtraction (paper Sect. 4)."""
