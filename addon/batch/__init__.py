"""The batch layer: ``volray render``, rendering a volume file (or a time series) to EXR frames without a .blend.

The pure part (no bpy) is the command line (``args``), frames and their files (``frames``), the generated
cameras (``cameras``), a frame's EXR file (``frame_exr``), progress and cost (``progress``) and the job, plain
values a Dask worker receives as JSON (``job``). The Blender part renders: ``frame_renderer`` builds the scene
and renders frames through the VOLRAY engine, ``cli`` runs a whole command in this process or on a Dask cluster
(``dask_worker``, reached on the workers through ``dask_entry`` by path), and ``command`` registers it as
``blender -c volray render``. Nothing is imported here: each module is imported where it is used.

Frames, cameras and files are functions of the frame number alone (never of which frames a run happens to
render), so ``--shard``, ``--resume`` and a Dask cluster give the same files as one process.
"""
