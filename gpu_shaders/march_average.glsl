/* Average mode: length-weighted mean of the value over the chord (trapezoid per segment).
 * march_begin: the value at span.x. march_segment: adds the segment's trapezoid; never stops
 * early. march_end: rgb = Chat(mean) over the length covered (all of it unless truncated),
 * alpha 1, depth = span.x. */

struct MarchState {
  float value_front;
  float integral;
};

bool march_begin(Ray ray, inout Segment seg, out MarchState state, inout March m)
{
  state.value_front = sample_volume(ray_point(ray, seg.front));
  state.integral = 0.0;
  return true;
}

int march_segment(Ray ray, inout Segment seg, inout MarchState state, inout March m)
{
  float value_back = sample_volume(ray_point(ray, seg.back));
  state.integral += 0.5 * (state.value_front + value_back) * (seg.back - seg.front);
  state.value_front = value_back;
  return STEP_NEXT;
}

void march_end(Ray ray, Segment seg, MarchState state, inout March m)
{
  float covered = seg.front - seg.span.x;
  float mean = covered > 0.0 ? state.integral / covered : state.value_front;
  m.acc = vec4(classify(mean).rgb, 1.0);
  m.depth = seg.span.x;
}
