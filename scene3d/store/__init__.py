"""The bottom layer for what scene3d keeps on disk for itself: files written atomically
(:mod:`scene3d.store.atomic`) and the cache of slow results (:mod:`scene3d.store.cache`).

It knows no scene, object or format of the users' (those are read and written at the edge, in
scene3d.io and scene3d.writers) and imports nothing from scene3d but scene3d.errors, so every
stage may use it (tests/test_layers.py holds it to that).
"""
