/* Average mode: length-weighted mean of the value over the chord.
 *
 * Exact (default): the ray is cut at the voxel-centre planes (cell_lib.glsl) and the cubic of each cell is
 * integrated exactly, so the mean is the trilinear field's own, at any step.
 * VOLRAY_SAMPLED: a trapezoid per segment from the values at its ends.
 * Exact: march_begin integrates the first cell, march_segment every cell the ray enters before the
 * segment's back, each whole (the step only sets how the walk is chunked). Sampled: march_begin takes the
 * value at span.x, march_segment adds the segment's trapezoid. Never stops early.
 * march_end: rgb = Chat(mean) over the length covered (all of it unless truncated), alpha 1, depth = span.x. A
 * later piece of the ray (crop box kept outside) adds to the integral and length in m.carry. */

struct MarchState {
  float value_front;
  float integral;       /* over the pieces marched so far, this one included */
  float covered_before; /* the earlier pieces' length (crop box kept outside) */
#ifndef VOLRAY_SAMPLED
  CellWalk walk;
  float covered_until; /* the walk has integrated [span.x, covered_until] */
#endif
};

#ifndef VOLRAY_SAMPLED
/* The integral of the current cell's cubic up to the ray's end. */
void average_cell(inout MarchState state, float t_end)
{
  float b = min(state.walk.t_exit, t_end);
  float len = b - state.walk.t_ref;
  if (len > 0.0) {
    vec4 c = cell_cubic(state.walk);
    state.integral += len * (c.x + len * (0.5 * c.y + len * (c.z / 3.0 + len * (0.25 * c.w))));
    state.covered_until = b;
  }
}
#endif

bool march_begin(Ray ray, inout Segment seg, out MarchState state, inout March m)
{
  state.integral = m.carry.x; /* 0, or the earlier pieces' integral and length */
  state.covered_before = m.carry.y;
#ifdef VOLRAY_SAMPLED
  state.value_front = sample_volume(ray_point(ray, seg.front));
#else
  state.walk = cell_walk_begin(ray, seg.front);
  state.value_front = cell_eval(cell_cubic(state.walk), 0.0);
  state.covered_until = seg.front;
  average_cell(state, seg.span.y);
#endif
  return true;
}

int march_segment(Ray ray, inout Segment seg, inout MarchState state, inout March m)
{
#ifdef VOLRAY_SAMPLED
  float value_back = sample_volume(ray_point(ray, seg.back));
  state.integral += 0.5 * (state.value_front + value_back) * (seg.back - seg.front);
  state.value_front = value_back;
#else
  /* Every cell that starts before the segment's back, each integrated whole when the walk enters it. */
  while (state.walk.t_exit < seg.back && seg.steps < seg.max_steps) {
    cell_walk_advance(state.walk);
    seg.steps++; /* cells count against the iteration cap too */
    m.samples += 1.0; /* a cell evaluated */
    average_cell(state, seg.span.y);
  }
  return cell_march_on(seg, state.walk);
#endif
  return STEP_NEXT;
}

void march_end(Ray ray, Segment seg, MarchState state, inout March m)
{
#ifdef VOLRAY_SAMPLED
  float covered = state.covered_before + (seg.front - seg.span.x);
#else
  float covered = state.covered_before + (state.covered_until - seg.span.x);
#endif
  float mean = covered > 0.0 ? state.integral / covered : state.value_front;
  m.acc = vec4(classify(mean).rgb, 1.0);
  m.carry = vec4(state.integral, covered, 0.0, 0.0);
  if (m.pieces == 0) {
    m.depth = seg.span.x;
  }
}
