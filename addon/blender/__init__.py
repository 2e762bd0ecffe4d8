"""blender layer."""
