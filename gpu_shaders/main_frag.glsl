/* VolRay ray caster entry point; the mode's march() is linked in by gpu_shaders/__init__.py.
 * Outputs: out_color = premultiplied linear RGBA; out_aux = (depth, samples, truncated, 0). */

void main()
{
  vec2 ndc = pixel_ndc(gl_FragCoord.xy);
  Ray ray = pixel_ray(ndc);
  vec2 span = ray_box_intersect(ray);
#ifdef VOLRAY_SCENE_DEPTH
  span.y = min(span.y, scene_depth_t(ray, ndc));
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
