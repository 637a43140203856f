"""Synthetic onboard sensing and V2V for Sightline.

Per-frame sensor models, pure functions of per-step :class:`~sensors.snapshot.Snapshot` objects
(camera, 2D LiDAR, camera–LiDAR association, the V2V link budget), and the per-run state that links
frames (:class:`~sensors.pipeline.SensorPipeline`, the eq. (11) fusion's tracks, the V2V network), seeded
explicitly; see ARCHITECTURE.md, "Snapshot". Nothing here imports SUMO.
"""
