/* MIP and MinIP: the largest (VOLRAY_MODE_MIP) or smallest value along the chord.
 *
 * Exact (default): the ray is cut at the voxel-centre planes (cell_lib.glsl); in each cell the value is a
 * cubic in t whose extremum is at a piece's ends or at a root of its derivative, so the result is the
 * extremum of the trilinear field itself, at any step. march_begin: the walk and the value at span.x.
 * march_segment: every cell the ray enters before the segment's back, each taken whole (so the step only
 * sets how the walk is chunked); a cell whose corners cannot beat the best value so far is skipped.
 * VOLRAY_SAMPLED: the value at each segment's back only (every boundary and both ends are sampled); misses
 * the peaks between samples, cheaper per segment.
 * Both never stop early. march_end: rgb = Chat(value), alpha 1, depth = where the value was found; a later piece
 * of the ray (crop box kept outside) starts from that value (extreme_resume).
 * VOLRAY_MIXTURE (channels, with VOLRAY_SAMPLED only): each channel's extremum on its own (state.best_channels),
 * the colours added (mixture_lib.glsl additive_colour); depth = the ray's entry. */

struct MarchState {
  float best;
  float best_t;
#ifdef VOLRAY_MIXTURE
  vec4 best_channels;
#endif
#ifndef VOLRAY_SAMPLED
  CellWalk walk;
#endif
};

void extreme_consider(inout MarchState state, float value, float t)
{
#ifdef VOLRAY_MODE_MIP
  bool better = value > state.best;
#else
  bool better = value < state.best;
#endif
  if (better) {
    state.best = value;
    state.best_t = t;
  }
}

#ifndef VOLRAY_SAMPLED
/* The whole of the current cell up to the ray's end: its far end and the cubic's critical points inside.
 * Skipped when the corners' range shows nothing in the cell can beat the best so far. */
void extreme_cell(inout MarchState state, float t_end)
{
  float b = min(state.walk.t_exit, t_end);
  if (!(b > state.walk.t_ref)) {
    return;
  }
#  ifdef VOLRAY_MODE_MIP
  if (!(cell_max(state.walk) > state.best)) {
    return;
  }
#  else
  if (!(cell_min(state.walk) < state.best)) {
    return;
  }
#  endif
  vec4 c = cell_cubic(state.walk);
  float len = b - state.walk.t_ref;
  extreme_consider(state, cell_eval(c, len), b);
  vec2 r = cell_critical(c);
  if (r.x > 0.0 && r.x < len) {
    extreme_consider(state, cell_eval(c, r.x), state.walk.t_ref + r.x);
  }
  if (r.y > 0.0 && r.y < len) {
    extreme_consider(state, cell_eval(c, r.y), state.walk.t_ref + r.y);
  }
}
#endif

#ifdef VOLRAY_CROP_OUTSIDE
/* A later piece of the ray starts from the earlier pieces' extremum (m.carry, found at m.depth), which keeps
 * ties. */
void extreme_resume(inout MarchState state, March m)
{
  if (m.pieces == 0) {
    return;
  }
#  ifdef VOLRAY_MIXTURE
#    ifdef VOLRAY_MODE_MIP
  state.best_channels = max(m.carry, state.best_channels);
#    else
  state.best_channels = min(m.carry, state.best_channels);
#    endif
  state.best_t = m.depth;
#  else
  float value = state.best, t = state.best_t;
  state.best = m.carry.x;
  state.best_t = m.depth;
  extreme_consider(state, value, t);
#  endif
}
#endif

bool march_begin(Ray ray, inout Segment seg, out MarchState state, inout March m)
{
  state.best_t = seg.front;
#ifdef VOLRAY_MIXTURE
  state.best_channels = channel_values(ray_point(ray, seg.front));
#endif
#ifdef VOLRAY_SAMPLED
  state.best = sample_volume(ray_point(ray, seg.front));
#else
  state.walk = cell_walk_begin(ray, seg.front);
  state.best = cell_eval(cell_cubic(state.walk), 0.0);
#endif
#ifdef VOLRAY_CROP_OUTSIDE
  extreme_resume(state, m);
#endif
#ifndef VOLRAY_SAMPLED
  extreme_cell(state, seg.span.y);
#endif
  return true;
}

int march_segment(Ray ray, inout Segment seg, inout MarchState state, inout March m)
{
#if defined(VOLRAY_MIXTURE)
  vec4 v = channel_values(ray_point(ray, seg.back));
#  ifdef VOLRAY_MODE_MIP
  state.best_channels = max(state.best_channels, v);
#  else
  state.best_channels = min(state.best_channels, v);
#  endif
#elif defined(VOLRAY_SAMPLED)
  extreme_consider(state, sample_volume(ray_point(ray, seg.back)), seg.back);
#else
  /* Every cell that starts before the segment's back, each taken whole when the walk enters it. */
  while (state.walk.t_exit < seg.back && seg.steps < seg.max_steps) {
    cell_walk_advance(state.walk);
    seg.steps++; /* cells count against the iteration cap too */
    m.samples += 1.0; /* a cell evaluated */
    extreme_cell(state, seg.span.y);
  }
  return cell_march_on(seg, state.walk);
#endif
  return STEP_NEXT;
}

void march_end(Ray ray, Segment seg, MarchState state, inout March m)
{
#ifdef VOLRAY_MIXTURE
  m.acc = vec4(additive_colour(state.best_channels), 1.0);
  m.carry = state.best_channels;
#else
  m.acc = vec4(classify(state.best).rgb, 1.0);
  m.carry = vec4(state.best);
#endif
  m.depth = state.best_t;
}
