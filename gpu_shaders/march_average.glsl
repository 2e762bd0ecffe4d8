/* Average mode: length-weighted mean of the value over the chord (trapezoid per segment);
 * rgb = Chat(mean), alpha 1 where the ray hits. */

March march(Ray ray, vec2 span, float jitter)
{
  float dt = params.march.x;
  int max_iterations = int(params.march.w);
  March m = march_init();
  float value_front = sample_volume(ray_point(ray, span.x));
  float integral = 0.0;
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
    float value_back = sample_volume(ray_point(ray, seg_back));
    integral += 0.5 * (value_front + value_back) * (seg_back - seg_front);
    value_front = value_back;
    seg_front = seg_back;
    m.samples += 1.0;
    k++;
  }
  float covered = seg_front - span.x;
  float mean = covered > 0.0 ? integral / covered : value_front;
  m.acc = vec4(classify(mean).rgb, 1.0);
  m.depth = span.x;
  return m;
}
