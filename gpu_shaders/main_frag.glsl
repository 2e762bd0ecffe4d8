/* VolRay ray caster entry point and the one march loop; the mode's phases (march_begin,
 * march_segment, march_end: contract in march_common.glsl) are linked in before this file by
 * gpu_shaders/__init__.py; march() runs them over one piece of the ray, main() over each piece. Outputs: out_color = premultiplied linear RGBA;
 * out_aux = (depth, samples, truncated, 0). */

/* March one piece of the ray into m: the whole span, or one of the two a crop box kept outside leaves (then the
 * second resumes from the first's result: each mode's march_begin reads m). The iteration cap is the
 * invocation's, so a later piece gets what the earlier ones left. */
void march(Ray ray, vec2 span, float jitter, inout March m)
{
  Segment seg = segment_begin(span, jitter);
  seg.max_steps -= m.steps;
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
        m.done = true;
        break;
      }
    }
  }
  m.steps += seg.steps;
  m.truncated = m.truncated || seg.truncated;
  march_end(ray, seg, state, m);
  m.pieces += 1;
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
  vec2 first = span;
#ifdef VOLRAY_CROP_OUTSIDE
  vec2 second;
  split_at_crop_gap(ray, span, first, second);
  if (!(first.x < first.y) && !(second.x < second.y)) {
#else
  if (!(first.x < first.y)) {
#endif
    out_color = vec4(0.0);
    out_aux = vec4(-1.0, 0.0, 0.0, 0.0);
    return;
  }
  float jitter = (params.march.y > 0.0) ? pixel_jitter(gl_FragCoord.xy, params.frame.z) : 0.0;
  March m = march_init();
  if (first.x < first.y) {
    march(ray, first, jitter, m);
  }
#ifdef VOLRAY_CROP_OUTSIDE
  if (second.x < second.y && !m.done && !m.truncated) {
    march(ray, second, jitter, m);
  }
#endif
  out_color = m.acc;
  /* Depth out as world distance from the near plane, as every caller reads it (-1: no hit). */
  out_aux = vec4((m.depth > NO_DEPTH) ? m.depth - ray.t_near : -1.0, m.samples, m.truncated ? 1.0 : 0.0, 0.0);
}
