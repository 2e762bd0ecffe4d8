/* Opaque scene geometry in front of the volume (viewport overlay): rays end at the depth
 * buffer. Compiled in only when a depth texture is given. */

/* The ray's t at the opaque surface of this pixel; huge where there is none. */
float scene_depth_t(Ray ray, vec2 ndc)
{
  float depth = texelFetch(scene_depth_tx, ivec2(gl_FragCoord.xy), 0).r;
  if (depth >= 1.0) {
    return 3.0e38;
  }
  vec4 p = params.ndc_to_world * vec4(ndc, 2.0 * depth - 1.0, 1.0);
  return dot(p.xyz / p.w - ray.origin_ws, ray.dir_ws);
}
