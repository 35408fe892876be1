"""famsim on a real stand: the wire protocol, a hardware-in-the-loop simulator on the same
wire, and the real-time loop that runs a law on either (issue 11).

- :mod:`famsim.hardware.protocol`: one UDP datagram per sample each way (byte tables).
- :mod:`famsim.hardware.serve`: ``famsim stand serve``, a slider or joint stand simulated in real time.
- :mod:`famsim.hardware.stand`: :class:`HardwareStand`, a stand on the network behind
  famsim's Stand protocol.
- :mod:`famsim.hardware.run`: ``famsim stand run``, the loop, its safety and its files.
- :mod:`famsim.hardware.joint_run`: the same for a joint experiment (two channels).
- :mod:`famsim.hardware.realtime`: deadlines, sleeping then spinning, pinning, SCHED_FIFO.
"""

from famsim.hardware.protocol import ProtocolError
from famsim.hardware.stand import DeviceError, HardwareStand

__all__ = ["DeviceError", "HardwareStand", "ProtocolError"]
