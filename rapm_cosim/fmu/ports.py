"""The port names of the FMUs, in the order the components and the in-process loop use them.

One home for the names users wire against: the FMU interface declarations
(:mod:`rapm_cosim.fmu.interface`), the components, the shipped systems and the in-process
loop's result columns all take them from here.
"""

from __future__ import annotations

from rapm_cosim.control.base import INPUT_NAMES

#: outputs of RoseTrajectory (the reference and its derivatives)
TRAJECTORY_OUTPUTS = ("x_d", "y_d", "vx_d", "vy_d", "ax_d", "ay_d")
#: outputs of RapmPlant (end-effector state, then the six absolute joint angles)
PLANT_OUTPUTS = ("x", "y", "vx", "vy", "q_a1", "q_a2", "q_a3", "q_b1", "q_b2", "q_b3")
#: the actuator torques, controller outputs and plant inputs
TORQUES = ("tau_a1", "tau_a2", "tau_a3")
#: inputs of the controller FMUs: the argument order of ``Controller.step``
CONTROLLER_INPUTS = INPUT_NAMES
