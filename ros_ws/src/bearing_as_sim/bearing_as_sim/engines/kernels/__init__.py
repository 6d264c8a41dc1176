"""Compiled (numba) forms of engine steps, each tested against its numpy form; numba is optional."""
