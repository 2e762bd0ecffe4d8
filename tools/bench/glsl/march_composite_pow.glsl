/* Benchmark only (tools/bench): classical post-classification with the opacity correction
 *   A = 1 - (1 - alpha_ref)^(len / L_ref)
 * in float32, the form VolRay does NOT use (shared/design/NUMERICS.md, "Guards"). It is linked
 * like a product mode (the march skeleton of march_common.glsl and main_frag.glsl) by
 * tools/bench/pow_variant.py; the LUT's alpha channel holds alpha_ref (not kappa), and
 * BENCH_INV_REF_LENGTH is 1 / L_ref in world units. Same segments, depth and early termination
 * as march_composite.glsl without features; only the segment opacity differs. */

struct MarchState {
  float unused;
};

bool march_begin(Ray ray, inout Segment seg, out MarchState state, inout March m)
{
  state.unused = 0.0;
  return true;
}

int march_segment(Ray ray, inout Segment seg, inout MarchState state, inout March m)
{
  float len = seg.back - seg.front;
  vec4 tf = classify(sample_volume(ray_point(ray, seg.front)));
  float opacity = 1.0 - pow(1.0 - tf.a, len * BENCH_INV_REF_LENGTH);
  composite_front_to_back(m.acc, tf.rgb, opacity);
  if (m.depth < 0.0 && m.acc.a >= params.frame.w) {
    m.depth = seg.front;
  }
  return (m.acc.a >= params.march.z) ? STEP_DONE : STEP_NEXT;
}

void march_end(Ray ray, Segment seg, MarchState state, inout March m)
{
}
