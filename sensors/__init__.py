"""Synthetic onboard sensing and V2V for Sightline.

Pure functions of per-step :class:`~sensors.snapshot.Snapshot` objects: camera, 2D LiDAR,
camera–LiDAR association, V2V channel and the eq. (11) feature fusion. Nothing here imports SUMO.
"""
