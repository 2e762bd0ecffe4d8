/* Benchmark only (tools/bench): classical post-classification with the opacity correction
 *   A = 1 - (1 - alpha_ref)^(len / L_ref)
 * in float32, the form VolRay does NOT use (shared/design/NUMERICS.md, "Guards"). It is linked
 * like a product mode (the march skeleton of march_common.glsl and main_frag.glsl) by
 * tools/bench/pow_variant.py; the LUT's alpha channel holds alpha_ref (not kappa), and
 * BENCH_INV_REF_LENGTH is 1 / L_ref in world units. Same segments, depth and early termination
 * as march_composite.glsl without features; only the segment opacity differs. */

struct MarchState {
  vec4 block;      /* segments not yet folded into m.acc (composite_lib.glsl) */
  float remaining; /* transmittance in front of the block */
};

bool march_begin(Ray ray, inout Segment seg, out MarchState state, inout March m)
{
  state.block = vec4(0.0);
  state.remaining = 1.0;
  return true;
}

int march_segment(Ray ray, inout Segment seg, inout MarchState state, inout March m)
{
  float len = seg.back - seg.front;
  vec4 tf = classify(sample_volume(ray_point(ray, seg.front)));
  float opacity = 1.0 - pow(1.0 - tf.a, len * BENCH_INV_REF_LENGTH);
  composite_front_to_back(state.remaining, state.block, tf.rgb, opacity);
  if ((seg.steps & (COMPOSITE_BLOCK - 1)) == 0) {
    composite_fold(m.acc, state.block, state.remaining);
  }
  float total = m.acc.a + state.block.a;
  if (!(m.depth > NO_DEPTH) && total >= params.frame.w) {
    m.depth = seg.front;
  }
  return (total >= params.march.z) ? STEP_DONE : STEP_NEXT;
}

void march_end(Ray ray, Segment seg, MarchState state, inout March m)
{
  composite_fold(m.acc, state.block, state.remaining);
}
