"""Bringing a physical rig up: the wiring check and the speed-loop tuning.

Both talk to a rig through :class:`eccbridge.rig.Rig` only, so they run the same against the
board, the virtual device and the firmware in simavr (whose wiring faults the tests inject).
"""
