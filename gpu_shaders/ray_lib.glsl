/* Ray setup: pixel ray in world space and in texture space with the same parameter t (world
 * distance from the ray's origin, mu of the way from the near to the far plane: params), and a
 * robust ray/box intersection. */

struct Ray {
  vec3 origin_tx; /* texture-space point at t = 0 */
  vec3 dir_tx;    /* texture-space displacement per world unit */
  vec3 dir_ws;    /* unit world direction (for shading) */
  vec3 origin_ws; /* world point at t = 0 */
  float t_near;   /* the near plane's t (<= 0): rays start there at the earliest */
};

vec2 pixel_ndc(vec2 frag_coord)
{
  return frag_coord / params.frame.xy * 2.0 - 1.0;
}

Ray pixel_ray(vec2 ndc)
{
  vec3 chord_ws = params.dir_origin.xyz + ndc.x * params.dir_dx.xyz + ndc.y * params.dir_dy.xyz;
  vec3 chord_tx = params.dir_tx.xyz + ndc.x * params.dir_tx_dx.xyz + ndc.y * params.dir_tx_dy.xyz;
  float inv_length = inversesqrt(dot(chord_ws, chord_ws));
  Ray ray;
  ray.origin_tx = params.origin_tx.xyz + ndc.x * params.origin_tx_dx.xyz + ndc.y * params.origin_tx_dy.xyz;
  ray.dir_tx = chord_tx * inv_length;
  ray.dir_ws = chord_ws * inv_length;
  ray.origin_ws = params.origin_ws.xyz + ndc.x * params.origin_ws_dx.xyz + ndc.y * params.origin_ws_dy.xyz;
  ray.t_near = -params.origin_ws.w / inv_length;
  return ray;
}

vec3 ray_point(Ray ray, float t)
{
  return ray.origin_tx + t * ray.dir_tx;
}

/* Reciprocal that never divides by zero: axis-parallel rays get a huge finite value with the
 * direction's sign, so the slab test yields +-huge instead of 0 * inf = NaN. */
vec3 safe_reciprocal(vec3 d)
{
  const float tiny = 1e-30;
  vec3 mag = max(abs(d), vec3(tiny));
  return vec3(d.x < 0.0 ? -1.0 : 1.0, d.y < 0.0 ? -1.0 : 1.0, d.z < 0.0 ? -1.0 : 1.0) / mag;
}

/* Interval of t inside the texture-space box [lo, hi], clamped to start at the near plane. */
vec2 ray_aabb(Ray ray, vec3 lo, vec3 hi)
{
  vec3 inv = safe_reciprocal(ray.dir_tx);
  vec3 t0 = (lo - ray.origin_tx) * inv;
  vec3 t1 = (hi - ray.origin_tx) * inv;
  vec3 tmin = min(t0, t1);
  vec3 tmax = max(t0, t1);
  float t_enter = max(max(tmin.x, tmin.y), max(tmin.z, ray.t_near));
  float t_exit = min(min(tmax.x, tmax.y), tmax.z);
  return vec2(t_enter, t_exit);
}

vec2 ray_box_intersect(Ray ray)
{
  return ray_aabb(ray, vec3(0.0), vec3(1.0));
}

/* Per-pixel jitter in [0, 1): integer hash of the pixel and the frame seed (deterministic). */
float pixel_jitter(vec2 frag_coord, float seed)
{
  uvec3 v = uvec3(uvec2(frag_coord), uint(seed));
  v = v * 1664525u + 1013904223u;
  v.x += v.y * v.z;
  v.y += v.z * v.x;
  v.z += v.x * v.y;
  v ^= v >> 16u;
  v.x += v.y * v.z;
  return float(v.x >> 8u) * (1.0 / 16777216.0);
}
