"""The root of the exception tree, shared by the host and the simulator (the bottom layer).

Every error eccbridge or sim_backend raises on purpose derives from :class:`EccbridgeError`, so the
CLI can turn any of them into one clear line and a non-zero exit code. Each class carries that exit
code (the table is in the README) and lives with the code that raises it:

* here, :class:`UsageError`: bad input, raised by every layer that validates what it is given;
* :mod:`eccbridge.protocol`: :class:`~eccbridge.protocol.FrameError` for a malformed frame;
* :mod:`eccbridge.rig.errors`: the port, the handshake and the device's answers;
* :mod:`eccbridge.control.errors`: a controller that did not reach its target;
* :mod:`sim_backend.model.errors`: the physical model leaving its domain.

The CLI needs none of those classes: it reads ``exit_code`` off whatever it catches.
"""


class EccbridgeError(Exception):
    """Base of every deliberate eccbridge error."""

    exit_code = 1


class UsageError(EccbridgeError):
    """Bad input from the user: an unknown parameter, a value out of range, a broken file."""

    exit_code = 2


EXIT_INTERRUPTED = 130
"""Exit code after Ctrl-C, as shells report a SIGINT death."""
