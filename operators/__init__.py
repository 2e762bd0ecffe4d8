"""VolRay operators, grouped by what the user does (the top layer: may import every addon layer).

* ``import_volume``: File > Import (raw, NRRD, MetaImage, OpenVDB), drag and drop;
* ``render_helpers``: Object > Render with VolRay (Volume objects switched to VolRay);
* ``tf_tree``: editing a TF tree (new tree, auto window, refresh volume info, presets);
* ``tf_files``: TF files (VolRay JSON save / load, ParaView JSON and Slicer .vp import);
* ``clip_objects``: the clip entries of a volume (object panel: add, remove).
"""
