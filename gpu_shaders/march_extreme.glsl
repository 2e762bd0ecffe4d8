/* MIP and MinIP: the largest (VOLRAY_MODE_MIP) or smallest value along the chord.
 * march_begin: the value at span.x. march_segment: the value at the segment's back (so every
 * boundary and both ends are sampled); never stops early. march_end: rgb = Chat(value),
 * alpha 1, depth = where the value was found. */

struct MarchState {
  float best;
  float best_t;
};

bool march_begin(Ray ray, inout Segment seg, out MarchState state, inout March m)
{
  state.best = sample_volume(ray_point(ray, seg.front));
  state.best_t = seg.front;
  return true;
}

int march_segment(Ray ray, inout Segment seg, inout MarchState state, inout March m)
{
  float value = sample_volume(ray_point(ray, seg.back));
#ifdef VOLRAY_MODE_MIP
  bool better = value > state.best;
#else
  bool better = value < state.best;
#endif
  if (better) {
    state.best = value;
    state.best_t = seg.back;
  }
  return STEP_NEXT;
}

void march_end(Ray ray, Segment seg, MarchState state, inout March m)
{
  m.acc = vec4(classify(state.best).rgb, 1.0);
  m.depth = state.best_t;
}
