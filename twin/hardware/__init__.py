"""The prototype's interface board (Section 5.2-5.3), emulated, and the processes around it.

- :mod:`twin.hardware.board`: the board and drives (D/A, voltage to torque, encoders): pure;
- :mod:`twin.hardware.prototype`: the PC's control program (dead reckoning, Eq 40): pure;
- :mod:`twin.hardware.bridge`: ``omnitwin bridge``, the board as a process on Zenoh;
- :mod:`twin.hardware.controller_link`: a controller's end of the bridge (counts in, D/A out);
- :mod:`twin.hardware.plant_link`: the server's end (the drives' torques, faults flagged).
"""

from twin.hardware.board import Board, BoardParams
from twin.hardware.prototype import DeadReckoning, PrototypeController

__all__ = ["Board", "BoardParams", "DeadReckoning", "PrototypeController"]
