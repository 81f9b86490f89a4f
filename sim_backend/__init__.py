"""sim_backend: the simulated rig.

``sim_backend.model`` holds the paper's equations of motion (pure numerics, no protocol); later
parts put a virtual device and transports in front of it so that every test runs without hardware.
"""
