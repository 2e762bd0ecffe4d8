"""blender layer: the bpy glue. Imports render, gpu_shaders, io and core; never batch or operators.

* ``session``: the process state (caches, last render, warnings, histograms) and every handler; ``current()``;
* ``properties``: the per-object and per-scene VolRay settings;
* ``objects``, ``importer``: making VolRay objects, importing volume files (script API);
* ``tf_tree``: the transfer-function node tree (package);
* ``scene_volumes``: the visible VolRay objects of a scene as draw items;
* ``scene_draw``: the one scene drawing function of F12, Rendered viewports and the overlay;
* ``engine``: the VOLRAY render engine; ``viewport``: Rendered view and the Solid/Material overlay;
* ``panels``, ``sidebar``: the Properties editor panels and the View3D sidebar.
"""
