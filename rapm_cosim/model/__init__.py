"""The manipulator: parameters, kinematics, dynamics (Kane), plant, disturbance, sensors, trajectory.

May import: :mod:`rapm_cosim.common`, numpy and scipy. Bundled in every FMU; it knows
nothing of controllers, simulation loops, FMI or commands.
"""
