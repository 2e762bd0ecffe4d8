/* Rays start at the first visible macro cell found by rasterising the proxy faces
 * (VOLRAY_PROXY_START, with skipping). */

/* The ray's t at the first visible cell, less one step of safety (the rasterised position is
 * float32); the near plane's t (no cut) where this pixel's proxy pass drew nothing. */
float proxy_start_t(Ray ray, float dt)
{
  vec4 hit = texelFetch(proxy_tx, ivec2(gl_FragCoord.xy), 0);
  if (hit.w == 0.0) {
    return ray.t_near;
  }
  return dot(hit.xyz - ray.origin_ws, ray.dir_ws) - dt;
}
