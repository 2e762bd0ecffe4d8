/* Empty-space skipping over a macro-cell occupancy grid (compiled in only when enabled).
 * occupancy_tx holds, per macro cell, 1 where the TF gives any extinction over the cell's
 * value range (voxel range widened by the one-voxel trilinear footprint), else 0. */

/* True when the point's macro cell is empty. cell_exit is where the ray leaves the cell either
 * way, so an occupied cell is looked up once, not at every sample inside it. */
bool macro_cell_empty(Ray ray, float t, out float cell_exit)
{
  vec3 n = params.volume_size.xyz;
  vec3 cell_tx = params.macro.xyz / n; /* size of a macro cell in texture units */
  vec3 p = ray_point(ray, t);
  ivec3 cell = clamp(ivec3(floor(p / cell_tx)), ivec3(0), textureSize(occupancy_tx, 0) - 1);
  vec3 lo = vec3(cell) * cell_tx;
  vec3 hi = min(lo + cell_tx, vec3(1.0));
  cell_exit = ray_aabb(ray, lo, hi).y;
  return texelFetch(occupancy_tx, cell, 0).r == 0.0;
}

