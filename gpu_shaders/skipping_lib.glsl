/* Empty-space skipping over a macro-cell grid (compiled in only when enabled).
 * occupancy_tx holds, per macro cell, k / 255 (R8): k = 0 where the TF gives any extinction over the cell's
 * value range (voxel range widened by the one-voxel trilinear footprint), else the Chebyshev distance in cells
 * to the nearest such cell, capped (core/skipping.py empty_distance): the cube of 2k - 1 cells around an empty
 * cell is all empty, so one fetch passes over several cells. */

/* Per-ray constants of the cell lookups, in macro-cell units (cell c spans [c, c + 1) per axis). On llvmpipe
 * every lane runs every instruction of the march loop (a branch masks lanes, it does not jump), so a lookup is a
 * handful of multiply-adds: no division, no two-sided box test. */
struct MacroWalk {
  vec3 origin;  /* the ray at t = 0 */
  vec3 dir;     /* per world unit */
  vec3 inv_dir; /* safe_reciprocal(dir) */
  vec3 side;    /* 1 on the axes the ray goes up (it leaves a box by the high face), else 0 */
  vec3 reach;   /* +1 / -1: the exit face of a larger box lies this way */
  ivec3 last;   /* the grid's last cell */
};

MacroWalk macro_walk(Ray ray)
{
  MacroWalk w;
  vec3 cells = params.volume_size.xyz / params.macro.xyz; /* per texture unit */
  w.origin = ray.origin_tx * cells;
  w.dir = ray.dir_tx * cells;
  w.inv_dir = safe_reciprocal(w.dir);
  w.side = vec3(greaterThanEqual(w.inv_dir, vec3(0.0)));
  w.reach = 2.0 * w.side - 1.0;
  w.last = textureSize(occupancy_tx, 0) - 1;
  return w;
}

/* True when the point's macro cell is empty; box_exit is where the ray leaves the empty cube around it (the cell
 * itself when occupied), so an occupied cell is looked up once, not at every sample inside it. Points of the box
 * are at least a rounding above -1 cell, where ivec3() truncates to 0 as floor and a clamp would. A point a
 * rounding off a face may take the neighbouring cell, which is harmless: within half a voxel of a cell,
 * trilinear reads only its widened footprint. */
bool macro_cell_empty(MacroWalk w, float t, out float box_exit)
{
  ivec3 cell = min(ivec3(w.origin + t * w.dir), w.last);
  float distance = texelFetch(occupancy_tx, cell, 0).r * 255.0;
  vec3 face = vec3(cell) + w.side + w.reach * max(distance - 1.0, 0.0);
  vec3 t_face = (face - w.origin) * w.inv_dir;
  box_exit = min(min(t_face.x, t_face.y), t_face.z);
  return distance > 0.5;
}
