/* The trilinear field along a ray, exactly, one cell at a time (linked into mip, minip, average and iso).
 *
 * Cells of the interpolant lie between the planes of voxel centres (index i = 0 .. n-1 per axis), plus the
 * clamped border beyond the first and last centre, where the field is constant along that axis
 * (docs/CONVENTIONS.md). Inside one cell the value along the ray is a cubic in t (Marmitt et al. 2004),
 * built from the cell's 8 corner texels (texelFetch: no filtering, exact on every Blender), so a mode can
 * take its exact extremum (ends and roots of the derivative), mean (the cubic's integral) or first crossing.
 *
 * The walk is a 3D DDA over cell slots: slot s on an axis spans index [s, s + 1]; s = -1 and s = n - 1 are
 * the clamped borders. Plane crossings are recomputed from the plane's index (never accumulated) and every
 * advance moves one slot, so the walk always progresses and ends after at most nx + ny + nz + 3 cells. Each
 * cell fetches its 8 corners (keeping the 4 of the face crossed was measured slower on llvmpipe: the branch
 * per axis diverges across pixels). The corners' range bounds the field in the cell (trilinear weights are a
 * convex combination), so a mode can skip the cubic where the range shows the cell cannot matter. Values are
 * in the shader's units (stored texels, see sample_volume).
 *
 * In the march loop a mode takes each cell whole when the walk enters it (cell_march: every cell entered
 * before the segment's back), then jumps the segment cursor to the last boundary inside the current cell:
 * the segments in between add nothing more, so the step only chunks the walk and costs little below a
 * voxel. */

#define CELL_NONE 3.0e38 /* "no further plane on this axis" */

struct CellWalk {
  vec3 p0;      /* index coordinates of the ray at t = 0: p(t) = p0 + t * dp */
  vec3 dp;
  vec3 inv_dp;  /* safe reciprocal of dp */
  ivec3 step;   /* +1 / -1 per axis: the direction slots advance in */
  ivec3 size;   /* voxels per axis */
  ivec3 slot;   /* the current cell */
  vec3 t_next;  /* t of the next plane crossing per axis (CELL_NONE: none) */
  float t_ref;  /* the cell's entry: the cubic's origin */
  float t_exit; /* where the ray leaves the cell */
  vec4 lo_x;    /* corners at x = i0 over (y0 z0, y1 z0, y0 z1, y1 z1) */
  vec4 hi_x;    /* corners at x = i1, same order */
};

float cell_texel(ivec3 i)
{
  return texelFetch(volume_tx, i, 0).r * params.value_map.x + params.value_map.y;
}

/* Corner index of a slot's low (side 0) or high (side 1) face on an axis, clamped to the volume. */
ivec3 cell_lo_index(CellWalk w)
{
  return clamp(w.slot, ivec3(0), w.size - 1);
}

ivec3 cell_hi_index(CellWalk w)
{
  return clamp(w.slot + 1, ivec3(0), w.size - 1);
}

float cell_plane_t(CellWalk w, int axis)
{
  int plane = w.slot[axis] + (w.step[axis] > 0 ? 1 : 0);
  if (plane < 0 || plane > w.size[axis] - 1) {
    return CELL_NONE;
  }
  return (float(plane) - w.p0[axis]) * w.inv_dp[axis];
}

/* Start a walk at ray distance t (the slot is the cell the ray enters there). */
CellWalk cell_walk_begin(Ray ray, float t)
{
  CellWalk w;
  w.size = textureSize(volume_tx, 0);
  vec3 n = vec3(w.size);
  w.p0 = ray.origin_tx * n - 0.5;
  w.dp = ray.dir_tx * n;
  w.inv_dp = safe_reciprocal(w.dp);
  w.step = ivec3(w.dp.x < 0.0 ? -1 : 1, w.dp.y < 0.0 ? -1 : 1, w.dp.z < 0.0 ? -1 : 1);
  vec3 p = w.p0 + t * w.dp;
  ivec3 s_up = ivec3(floor(p));
  ivec3 s_down = ivec3(ceil(p)) - 1; /* on a plane, the cell ahead: [i, i + 1] going up, [i - 1, i] down */
  w.slot = clamp(ivec3(w.step.x > 0 ? s_up.x : s_down.x, w.step.y > 0 ? s_up.y : s_down.y,
                       w.step.z > 0 ? s_up.z : s_down.z), ivec3(-1), w.size - 1);
  w.t_next = vec3(cell_plane_t(w, 0), cell_plane_t(w, 1), cell_plane_t(w, 2));
  w.t_ref = t;
  w.t_exit = min(min(w.t_next.x, w.t_next.y), w.t_next.z);
  ivec3 i0 = cell_lo_index(w), i1 = cell_hi_index(w);
  w.lo_x = vec4(cell_texel(ivec3(i0.x, i0.y, i0.z)), cell_texel(ivec3(i0.x, i1.y, i0.z)),
                cell_texel(ivec3(i0.x, i0.y, i1.z)), cell_texel(ivec3(i0.x, i1.y, i1.z)));
  w.hi_x = vec4(cell_texel(ivec3(i1.x, i0.y, i0.z)), cell_texel(ivec3(i1.x, i1.y, i0.z)),
                cell_texel(ivec3(i1.x, i0.y, i1.z)), cell_texel(ivec3(i1.x, i1.y, i1.z)));
  return w;
}

/* Move into the next cell along the ray. */
void cell_walk_advance(inout CellWalk w)
{
  int axis = (w.t_next.x <= w.t_next.y) ? ((w.t_next.x <= w.t_next.z) ? 0 : 2) : ((w.t_next.y <= w.t_next.z) ? 1 : 2);
  w.t_ref = w.t_next[axis];
  w.slot[axis] += w.step[axis];
  w.t_next[axis] = cell_plane_t(w, axis);
  w.t_exit = min(min(w.t_next.x, w.t_next.y), w.t_next.z);
  ivec3 i0 = cell_lo_index(w), i1 = cell_hi_index(w);
  w.lo_x = vec4(cell_texel(ivec3(i0.x, i0.y, i0.z)), cell_texel(ivec3(i0.x, i1.y, i0.z)),
                cell_texel(ivec3(i0.x, i0.y, i1.z)), cell_texel(ivec3(i0.x, i1.y, i1.z)));
  w.hi_x = vec4(cell_texel(ivec3(i1.x, i0.y, i0.z)), cell_texel(ivec3(i1.x, i1.y, i0.z)),
                cell_texel(ivec3(i1.x, i0.y, i1.z)), cell_texel(ivec3(i1.x, i1.y, i1.z)));
}

/* The range of the 8 corners: the field's bounds in the cell. */
float cell_max(CellWalk w)
{
  vec4 m = max(w.lo_x, w.hi_x);
  return max(max(m.x, m.y), max(m.z, m.w));
}

float cell_min(CellWalk w)
{
  vec4 m = min(w.lo_x, w.hi_x);
  return min(min(m.x, m.y), min(m.z, m.w));
}

/* Cubic coefficients (constant first) of the value along the ray in the current cell, in s = t - t_ref. */
vec4 cell_cubic(CellWalk w)
{
  vec3 f0 = w.p0 + w.t_ref * w.dp - vec3(w.slot); /* cell coordinates at the entry */
  vec3 df = w.dp;
  vec4 dx = w.hi_x - w.lo_x;
  vec4 e0 = w.lo_x + dx * f0.x; /* along x: e0 + s e1, for (y0 z0, y1 z0, y0 z1, y1 z1) */
  vec4 e1 = dx * df.x;
  vec2 dc = e0.yw - e0.xz, dl = e1.yw - e1.xz;
  vec2 q0 = e0.xz + dc * f0.y; /* along y: q0 + s q1 + s^2 q2, for z0 and z1 */
  vec2 q1 = e1.xz + dc * df.y + dl * f0.y;
  vec2 q2 = dl * df.y;
  float h0 = q0.y - q0.x, h1 = q1.y - q1.x, h2 = q2.y - q2.x;
  return vec4(q0.x + h0 * f0.z, q1.x + h0 * df.z + h1 * f0.z, q2.x + h1 * df.z + h2 * f0.z, h2 * df.z);
}

float cell_eval(vec4 c, float s)
{
  return c.x + s * (c.y + s * (c.z + s * c.w));
}

/* Roots of the cubic's derivative (3 w s^2 + 2 z s + y), sorted; CELL_NONE where there is none. */
vec2 cell_critical(vec4 c)
{
  float a = 3.0 * c.w, b = 2.0 * c.z, k = c.y;
  if (a == 0.0) {
    return vec2(b != 0.0 ? -k / b : CELL_NONE, CELL_NONE);
  }
  float disc = b * b - 4.0 * a * k;
  if (disc < 0.0) {
    return vec2(CELL_NONE);
  }
  float q = -0.5 * (b + (b < 0.0 ? -sqrt(disc) : sqrt(disc)));
  float r1 = q / a;
  float r2 = (q != 0.0) ? k / q : r1;
  return vec2(min(r1, r2), max(r1, r2));
}

/* Gradient of the trilinear field at ray distance t in the walk's current cell, in world units (0 along
 * clamped axes, where the field is constant), as core/reference.sample_trilinear_gradient. */
vec3 cell_world_gradient(CellWalk w, float t)
{
  vec3 f = clamp(w.p0 + t * w.dp - vec3(w.slot), 0.0, 1.0);
  vec4 dx = w.hi_x - w.lo_x;
  float gx = mix(mix(dx.x, dx.y, f.y), mix(dx.z, dx.w, f.y), f.z);
  vec4 c = mix(w.lo_x, w.hi_x, f.x); /* x interpolated: (y0 z0, y1 z0, y0 z1, y1 z1) */
  float gy = mix(c.y - c.x, c.w - c.z, f.z);
  float gz = mix(c.z - c.x, c.w - c.y, f.y);
  vec3 g_tx = vec3(gx, gy, gz) * vec3(w.size); /* d/d(texture coordinate) = n d/d(index) */
  return transpose(mat3(params.world_to_texture)) * g_tx;
}

/* The march loop's side of a cell walk. After the mode has taken every cell entered before seg.back, the
 * segments that lie wholly inside the walk's current cell add nothing: jump to the last boundary before its
 * exit (STEP_JUMPED), else go on (STEP_NEXT). */
int cell_march_on(inout Segment seg, CellWalk w)
{
  int k = segment_boundary_before(seg, min(w.t_exit, seg.t_end));
  return segment_jump(seg, k) ? STEP_JUMPED : STEP_NEXT;
}
