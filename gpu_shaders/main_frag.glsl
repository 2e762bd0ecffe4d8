/* VolRay ray caster entry point and the one march loop; the mode's phases (march_begin,
 * march_segment, march_end: contract in march_common.glsl) are linked in before this file by
 * gpu_shaders/__init__.py. Outputs: out_color = premultiplied linear RGBA;
 * out_aux = (depth, samples, truncated, 0). */

March march(Ray ray, vec2 span, float jitter)
{
  March m = march_init();
  Segment seg = segment_begin(span, jitter);
  MarchState state;
  if (march_begin(ray, seg, state, m)) {
    while (segment_next(seg)) {
      int step = march_segment(ray, seg, state, m);
      if (step == STEP_JUMPED) {
        continue;
      }
      m.samples += 1.0;
      segment_advance(seg);
      if (step == STEP_DONE) {
        break;
      }
    }
  }
  m.truncated = seg.truncated;
  march_end(ray, seg, state, m);
  return m;
}

void main()
{
  vec2 ndc = pixel_ndc(gl_FragCoord.xy);
  Ray ray = pixel_ray(ndc);
  vec2 span = ray_box_intersect(ray);
#ifdef VOLRAY_SCENE_DEPTH
  span.y = min(span.y, scene_depth_t(ray, ndc));
#endif
#ifdef VOLRAY_CLIPPING
  span = clip_span(ray, span);
#endif
  if (!(span.x < span.y)) {
    out_color = vec4(0.0);
    out_aux = vec4(-1.0, 0.0, 0.0, 0.0);
    return;
  }
  float jitter = (params.march.y > 0.0) ? pixel_jitter(gl_FragCoord.xy, params.frame.z) : 0.0;
  March m = march(ray, span, jitter);
  out_color = m.acc;
  out_aux = vec4(m.depth, m.samples, m.truncated ? 1.0 : 0.0, 0.0);
}
