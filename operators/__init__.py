"""VolRay operators (import, render helpers)."""
