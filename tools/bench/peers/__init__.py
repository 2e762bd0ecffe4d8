"""Peers measured on the same scene, camera and TF as VolRay; each runs as its own process.

Every peer module has ``main(argv)`` with ``--scene --size --runs --out [--quick]`` and writes
``<out>/<peer>_<scene>.json``: ``{"records": [...], "info": {"summary", "notes", "failure"?}}``,
each record with an ``image_path`` (.npy, linear premultiplied RGBA, row 0 at the bottom) that the
runner compares with the reference.
"""
