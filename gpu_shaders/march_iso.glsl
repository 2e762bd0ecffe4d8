/* Isosurface mode: first point where the value reaches the isovalue.
 *
 * Exact (default): the ray is cut at the voxel-centre planes (cell_lib.glsl); in each cell the value is a
 * cubic in t, split at its critical points into monotone pieces, and the first piece that reaches the
 * isovalue holds the first crossing, found by bisection on the cubic (Marmitt et al. 2004): thin surfaces
 * and caps between samples are found at any step.
 * VOLRAY_SAMPLED: the value at each segment's back; at or above the isovalue, the crossing is refined by
 * bisection inside the segment (misses a surface the ray enters and leaves between two samples).
 * Exact: march_begin searches the first cell, march_segment every cell the ray enters before the segment's
 * back, each whole (the step only sets how the walk is chunked); cells whose corners all lie below the
 * isovalue are skipped. Sampled: march_begin checks the value at span.x (false when it is already there),
 * march_segment the segment's back. Both are done at the crossing.
 * march_end: where there is a surface, rgb = Chat(iso) * |n . d| (two-sided headlight, n the exact world
 * gradient of the trilinear field there; 1 where it vanishes), alpha 1, depth = the surface's t. */

struct MarchState {
  bool hit;
  float t_hit;
#ifndef VOLRAY_SAMPLED
  CellWalk walk;
#endif
};

#ifndef VOLRAY_SAMPLED
/* First s in [a, b] with cubic(s) >= iso, for a monotone piece with cubic(a) < iso <= cubic(b). */
float iso_bisect(vec4 c, float iso, float a, float b)
{
  for (int i = 0; i < 30; i++) {
    float mid = 0.5 * (a + b);
    if (!(mid > a && mid < b)) {
      break; /* float32 cannot split it further */
    }
    if (cell_eval(c, mid) >= iso) {
      b = mid;
    }
    else {
      a = mid;
    }
  }
  return b;
}

/* The first crossing in the current cell up to the ray's end, if any: the cubic is split at its critical
 * points into monotone pieces and the first piece that reaches the isovalue is bisected. Skipped when the
 * corners' range lies below the isovalue. */
bool iso_cell(inout MarchState state, float iso, float t_end)
{
  float len = min(state.walk.t_exit, t_end) - state.walk.t_ref;
  if (!(len > 0.0) || !(cell_max(state.walk) >= iso)) {
    return false;
  }
  vec4 c = cell_cubic(state.walk);
  vec2 r = cell_critical(c);
  float ends[4] = float[4](0.0, clamp(r.x, 0.0, len), clamp(r.y, 0.0, len), len);
  if (cell_eval(c, 0.0) >= iso) {
    state.t_hit = state.walk.t_ref;
    return true;
  }
  for (int i = 1; i < 4; i++) {
    if (cell_eval(c, ends[i]) >= iso) {
      state.t_hit = state.walk.t_ref + iso_bisect(c, iso, ends[i - 1], ends[i]);
      return true;
    }
  }
  return false;
}
#endif

bool march_begin(Ray ray, inout Segment seg, out MarchState state, inout March m)
{
  float iso = params.mode_params.x;
  state.t_hit = seg.front;
#ifdef VOLRAY_SAMPLED
  state.hit = sample_volume(ray_point(ray, seg.front)) >= iso;
#else
  state.walk = cell_walk_begin(ray, seg.front);
  state.hit = iso_cell(state, iso, seg.span.y);
#endif
  return !state.hit;
}

int march_segment(Ray ray, inout Segment seg, inout MarchState state, inout March m)
{
  float iso = params.mode_params.x;
#ifdef VOLRAY_SAMPLED
  if (!(sample_volume(ray_point(ray, seg.back)) >= iso)) {
    return STEP_NEXT;
  }
  /* Bisection between the last sample below and the first at or above the isovalue. */
  float a = seg.front, b = seg.back;
  for (int i = 0; i < 12; i++) {
    float mid = 0.5 * (a + b);
    if (sample_volume(ray_point(ray, mid)) >= iso) {
      b = mid;
    }
    else {
      a = mid;
    }
  }
  state.hit = true;
  state.t_hit = b;
  return STEP_DONE;
#else
  /* Every cell that starts before the segment's back, each searched whole when the walk enters it. */
  while (state.walk.t_exit < seg.back && seg.steps < seg.max_steps) {
    cell_walk_advance(state.walk);
    seg.steps++; /* cells count against the iteration cap too */
    m.samples += 1.0; /* a cell evaluated */
    if (iso_cell(state, iso, seg.span.y)) {
      state.hit = true;
      return STEP_DONE;
    }
  }
  return cell_march_on(seg, state.walk);
#endif
}

void march_end(Ray ray, Segment seg, MarchState state, inout March m)
{
  if (state.hit) {
#ifdef VOLRAY_SAMPLED
    CellWalk walk = cell_walk_begin(ray, state.t_hit); /* the cell at the surface */
#else
    CellWalk walk = state.walk;
#endif
    /* |n . d| as docs/CONVENTIONS.md and the reference define it (no ambient term: that is composite
     * shading's); 1 where the gradient vanishes. */
    vec3 gradient = cell_world_gradient(walk, state.t_hit);
    float len = length(gradient);
    float shade = (len > params.mode_params.z) ? abs(dot(gradient / len, ray.dir_ws)) : 1.0;
    m.acc = vec4(classify(params.mode_params.x).rgb * shade, 1.0);
    m.depth = state.t_hit;
    m.done = true; /* also for a hit at the piece's start: a later piece is not searched */
  }
}
