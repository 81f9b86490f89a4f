"""eccbridge: host side of the two-eccentric vibration-driven robot rig.

The host talks to the rig (or to its simulated stand-in in :mod:`sim_backend`) over one binary
protocol, described normatively in ``docs/protocol.md``.
"""

__version__ = "0.1.0"
