/* Benchmark only: one trilinear fetch per segment (at its front) and nothing else, the
 * practical upper bound of any marching variant on this machine. march_end writes the sum out
 * (scaled to nothing) so the fetches are not optimised away; depth stays -1. */

struct MarchState {
  float sum;
};

bool march_begin(Ray ray, inout Segment seg, out MarchState state, inout March m)
{
  state.sum = 0.0;
  return true;
}

int march_segment(Ray ray, inout Segment seg, inout MarchState state, inout March m)
{
  state.sum += sample_volume(ray_point(ray, seg.front));
  return STEP_NEXT;
}

void march_end(Ray ray, Segment seg, MarchState state, inout March m)
{
  m.acc = vec4(state.sum * 1e-30, 0.0, 0.0, 0.0);
}
