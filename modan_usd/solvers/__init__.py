"""Solvers of the motion editor and generator (paper functions 4, 8, 9); posing lives in :mod:`.ik`."""
