"""Shared base of every layer: errors, scalar validation, the communication grid, the results CSV.

May import: the standard library and numpy only. Every other layer may import it, and
it is bundled in every FMU.
"""
