/* MIP and MinIP: the largest (VOLRAY_MODE_MIP) or smallest value along the chord, sampled at
 * every segment boundary and at both ends; rgb = Chat(value), alpha 1 where the ray hits. */

March march(Ray ray, vec2 span, float jitter)
{
  float dt = params.march.x;
  int max_iterations = int(params.march.w);
  March m = march_init();
  float best = sample_volume(ray_point(ray, span.x));
  float best_t = span.x;
  int k = (jitter > 0.0) ? 0 : 1;
  float t = span.x;
  int iterations = 0;
  while (t < span.y) {
    if (iterations >= max_iterations) {
      m.truncated = true;
      break;
    }
    iterations++;
    t = min(span.x + (float(k) + jitter) * dt, span.y);
    float value = sample_volume(ray_point(ray, t));
#ifdef VOLRAY_MODE_MIP
    bool better = value > best;
#else
    bool better = value < best;
#endif
    if (better) {
      best = value;
      best_t = t;
    }
    m.samples += 1.0;
    k++;
  }
  m.acc = vec4(classify(best).rgb, 1.0);
  m.depth = best_t;
  return m;
}
