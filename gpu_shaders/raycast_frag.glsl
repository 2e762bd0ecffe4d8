/* VolRay ray caster, composite (emission-absorption) mode.
 * Outputs: out_color = premultiplied linear RGBA; out_aux = (depth, samples, truncated, 0). */

struct March {
  vec4 acc;
  float depth;
  float samples;
  bool truncated;
};

/* Integrates [span.x, span.y] in segments cut at span.x + (k + j) * dt. */
March march_composite(Ray ray, vec2 span, float jitter)
{
  float dt = params.march.x;
  int max_steps = int(params.march.w);
  March m = March(vec4(0.0), -1.0, 0.0, false);
  float seg_front = span.x;
  int k = (jitter > 0.0) ? 0 : 1;
  int steps = 0;
  while (seg_front < span.y) {
    if (steps >= max_steps) {
      m.truncated = true;
      break;
    }
    /* Recomputed from k, not accumulated, so float32 drift never grows along the ray. */
    float seg_back = min(span.x + (float(k) + jitter) * dt, span.y);
    vec4 tf = classify(sample_volume(ray.origin_tx + seg_front * ray.dir_tx));
    composite_front_to_back(m.acc, tf.rgb, segment_opacity(tf.a * (seg_back - seg_front)));
    if (m.depth < 0.0 && m.acc.a >= params.frame.w) {
      m.depth = seg_front;
    }
    steps++;
    k++;
    seg_front = seg_back;
    if (m.acc.a >= params.march.z) {
      break;
    }
  }
  m.samples = float(steps);
  return m;
}

void main()
{
  Ray ray = pixel_ray(pixel_ndc(gl_FragCoord.xy));
  vec2 span = ray_box_intersect(ray);
  if (!(span.x < span.y)) {
    out_color = vec4(0.0);
    out_aux = vec4(-1.0, 0.0, 0.0, 0.0);
    return;
  }
  float jitter = (params.march.y > 0.0) ? pixel_jitter(gl_FragCoord.xy, params.frame.z) : 0.0;
  March m = march_composite(ray, span, jitter);
  out_color = m.acc;
  out_aux = vec4(m.depth, m.samples, m.truncated ? 1.0 : 0.0, 0.0);
}
