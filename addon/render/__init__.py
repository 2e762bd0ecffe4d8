"""render layer: ray casting on the GPU (needs a GPU context; no bpy.types). Imports core, io and gpu_shaders.

* ``params``: the uniform block (``MarchSettings``, ``pack_params``);
* ``textures``: uploads (volume, LUT, tables, scene depth, occupancy) and ``buffer_to_array``;
* ``resource_cache``: the ``Resources`` interface, ``Uncached`` and the content-keyed ``ResourceCache``;
* ``draw_items``: ``DrawItem``, the tables a variant needs, ``prepare_items`` (one texture, bricks, downsampled);
* ``raycast``: drawing items (``draw_item``, the proxy pass) and compositing a frame (``render_frame``).
"""
