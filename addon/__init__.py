"""VolRay's layers. Dependencies run one way, from the top of this list down, never back up:

* ``batch``   the batch command (``blender -c volray render``; ``./volray render`` is a shim to it);
* ``blender`` bpy glue: properties, the render engine, viewport, scene collection, panels, TF node tree,
  and the session object that owns process state and every handler;
* ``render``  what needs a GPU context but no ``bpy.types``: textures, the resource cache, draw items, frames;
* ``io``      pure file formats (no bpy): volume readers, sequences, TF JSON, ParaView/Slicer import, EXR;
* ``core``    pure numpy (no bpy): the volume model, windowing, TF and LUT, segment optics, pre-integration,
  camera math, skipping and bricking plans, the float64 reference, analytic scenes, metrics, and the one
  table of choices (``core.choices``) every enum and argparse option is generated from.

``gpu_shaders`` (beside ``addon``) is used by ``render`` only; ``operators`` (beside it too) sits on top.
``tests/core/test_layers.py`` checks the rule on the import graph; ``tests/core/test_pure_imports.py`` imports
every module of ``core`` and ``io`` with Blender's modules made unimportable.
"""
