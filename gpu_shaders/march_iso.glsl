/* Isosurface mode: first point where the value reaches the isovalue.
 * march_begin: the value at span.x (false when it is already there). march_segment: the value
 * at the segment's back; at or above the isovalue, the crossing is refined by bisection inside
 * the segment and the march is done. march_end: where there is a surface, rgb = Chat(iso)
 * shaded with a two-sided headlight on the world gradient, alpha 1, depth = the surface's t. */

struct MarchState {
  bool hit;
  float t_hit;
};

bool march_begin(Ray ray, inout Segment seg, out MarchState state, inout March m)
{
  state.hit = sample_volume(ray_point(ray, seg.front)) >= params.mode_params.x;
  state.t_hit = seg.front;
  return !state.hit;
}

int march_segment(Ray ray, inout Segment seg, inout MarchState state, inout March m)
{
  float iso = params.mode_params.x;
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
}

void march_end(Ray ray, Segment seg, MarchState state, inout March m)
{
  if (state.hit) {
    float shade = headlight(world_gradient(ray_point(ray, state.t_hit)), ray.dir_ws);
    m.acc = vec4(classify(params.mode_params.x).rgb * shade, 1.0);
    m.depth = state.t_hit;
  }
}
