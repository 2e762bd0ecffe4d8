/* Benchmark only: one trilinear fetch per step and nothing else, the practical upper bound
 * of any marching variant on this machine. The sum is written out so nothing is optimised away. */

March march(Ray ray, vec2 span, float jitter)
{
  float dt = params.march.x;
  int max_iterations = int(params.march.w);
  March m = march_init();
  float sum = 0.0;
  int k = (jitter > 0.0) ? 0 : 1;
  float t = span.x;
  int iterations = 0;
  while (t < span.y && iterations < max_iterations) {
    iterations++;
    sum += sample_volume(ray_point(ray, t));
    t = span.x + (float(k) + jitter) * dt;
    m.samples += 1.0;
    k++;
  }
  m.acc = vec4(sum * 1e-30, 0.0, 0.0, 0.0);
  return m;
}
