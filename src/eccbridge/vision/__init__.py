"""The camera as a sensor: markers, calibration, tracking, clock sync and live pose sources.

Modules (docs/tracking.md): :mod:`.layout` (where the markers are), :mod:`.calibration`
(pixels to metres on the markers' plane, saved as TOML), :mod:`.edges` and :mod:`.tracker`
(one frame to a pose), :mod:`.frames` (video files and cameras as frame sources; the structural
interface the simulated camera also serves), :mod:`.offline` (a whole video, its CSV),
:mod:`.sync` (video time to device time), :mod:`.live` and :mod:`.udp` (pose sources for the
control loop), :mod:`.sources` (the ``--pose`` spellings), :mod:`.rerun_view` (recordings),
:mod:`.sheet` (the printable marker sheet). OpenCV, the ``vision`` extra, is imported only by
the modules that need it (:func:`.opencv.require_opencv` first); this package itself imports
nothing, and never ``sim_backend``.
"""
