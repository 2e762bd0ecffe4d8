/* Ray setup: pixel ray in world space, mapped to texture space with the same parameter t
 * (world distance from the near-plane point), and a robust ray/box intersection. */

struct Ray {
  vec3 origin_tx; /* texture-space point at t = 0 */
  vec3 dir_tx;    /* texture-space displacement per world unit */
  vec3 dir_ws;    /* unit world direction (for shading) */
  vec3 near_ws;   /* world point at t = 0 (on the near plane) */
};

vec2 pixel_ndc(vec2 frag_coord)
{
  return frag_coord / params.frame.xy * 2.0 - 1.0;
}

Ray pixel_ray(vec2 ndc)
{
  vec3 near_ws = params.near_origin.xyz + ndc.x * params.near_dx.xyz + ndc.y * params.near_dy.xyz;
  vec3 dir_ws = params.dir_origin.xyz + ndc.x * params.dir_dx.xyz + ndc.y * params.dir_dy.xyz;
  dir_ws = normalize(dir_ws);
  Ray ray;
  ray.origin_tx = (params.world_to_texture * vec4(near_ws, 1.0)).xyz;
  ray.dir_tx = mat3(params.world_to_texture) * dir_ws;
  ray.dir_ws = dir_ws;
  ray.near_ws = near_ws;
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
  float t_enter = max(max(tmin.x, tmin.y), max(tmin.z, 0.0));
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
