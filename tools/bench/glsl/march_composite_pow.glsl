/* Benchmark only (tools/bench): classical post-classification with the opacity correction
 *   A = 1 - (1 - alpha_ref)^(len / L_ref)
 * in float32, the form VolRay does NOT use (shared/design/NUMERICS.md, "Guards"). It is linked
 * with the product's libraries (ray_lib, classify_lib, composite_lib, march_common, main_frag)
 * by tools/bench/pow_variant.py; the LUT's alpha channel holds alpha_ref (not kappa), and
 * BENCH_INV_REF_LENGTH is 1 / L_ref in world units. Same segments as march_composite.glsl. */

March march(Ray ray, vec2 span, float jitter)
{
  float dt = params.march.x;
  int max_iterations = int(params.march.w);
  March m = march_init();
  int k = (jitter > 0.0) ? 0 : 1;
  float seg_front = span.x;
  int iterations = 0;
  while (seg_front < span.y) {
    if (iterations >= max_iterations) {
      m.truncated = true;
      break;
    }
    iterations++;
    float seg_back = min(span.x + (float(k) + jitter) * dt, span.y);
    float len = seg_back - seg_front;
    vec4 tf = classify(sample_volume(ray_point(ray, seg_front)));
    float opacity = 1.0 - pow(1.0 - tf.a, len * BENCH_INV_REF_LENGTH);
    composite_front_to_back(m.acc, tf.rgb, opacity);
    m.samples += 1.0;
    if (m.depth < 0.0 && m.acc.a >= params.frame.w) {
      m.depth = seg_front;
    }
    k++;
    seg_front = seg_back;
    if (m.acc.a >= params.march.z) {
      break;
    }
  }
  return m;
}
