"""Firmware in the loop: the sketch's ELF on simavr, stepped in lockstep with the Python physics.

:mod:`.build` compiles the C harness (``harness.c``, on libsimavr) into a per-user cache,
:mod:`.harness` loads it with ctypes, and :class:`.device.FirmwareDevice` is a device core with
the same ``feed``/``step``/``drain`` interface as the virtual device, so every transport (the
``sim://`` URL, ``eccbridge sim``'s pseudo-terminal and TCP) serves it unchanged.
See ``docs/firmware-in-the-loop.md``.
"""
