/* Isosurface mode: first point where the value reaches the isovalue, refined by bisection,
 * shaded with a two-sided headlight on the world gradient; rgb = Chat(iso) * shade, alpha 1. */

March march(Ray ray, vec2 span, float jitter)
{
  float dt = params.march.x;
  float iso = params.mode_params.x;
  int max_iterations = int(params.march.w);
  March m = march_init();
  float t_prev = span.x;
  bool hit = sample_volume(ray_point(ray, span.x)) >= iso;
  float t_hit = span.x;
  int k = (jitter > 0.0) ? 0 : 1;
  int iterations = 0;
  while (!hit && t_prev < span.y) {
    if (iterations >= max_iterations) {
      m.truncated = true;
      break;
    }
    iterations++;
    float t = min(span.x + (float(k) + jitter) * dt, span.y);
    m.samples += 1.0;
    if (sample_volume(ray_point(ray, t)) >= iso) {
      /* Bisection between the last sample below and the first at or above the isovalue. */
      float a = t_prev, b = t;
      for (int i = 0; i < 12; i++) {
        float mid = 0.5 * (a + b);
        if (sample_volume(ray_point(ray, mid)) >= iso) {
          b = mid;
        }
        else {
          a = mid;
        }
      }
      hit = true;
      t_hit = b;
    }
    t_prev = t;
    k++;
  }
  if (hit) {
    float shade = headlight(world_gradient(ray_point(ray, t_hit)), ray.dir_ws);
    m.acc = vec4(classify(iso).rgb * shade, 1.0);
    m.depth = t_hit;
  }
  return m;
}
