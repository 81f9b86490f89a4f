"""The simulated camera: the rig filmed from above, rendered from the ground truth.

A pure renderer (:mod:`.render`) draws what a camera above the rig would see (:mod:`.scene`: the
case with its feet and markers, the eccentrics' discs with theirs, the sync LED, a textured floor)
through the optics and clock of :mod:`.optics` (resolution, frame rate, placement and tilt, lens
distortion, exposure and its motion blur, sensor noise, dropped frames, a clock with its own
offset and drift). :mod:`.live` ties it to a simulated device, the virtual one or the firmware
in simavr, tick by tick, and serves frames to a consumer (``--pose camera:sim``); :mod:`.video`
writes them to a video file with the truth beside it. It needs OpenCV (the ``vision`` extra)
and imports nothing of the host.
"""
