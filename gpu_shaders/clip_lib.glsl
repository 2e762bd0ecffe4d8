/* Clip planes and the crop box (VOLRAY_CLIPPING; addon/core/clipping.py replays it in float64): the ray's
 * interval is cut before the march, so the segments start and end exactly at the cuts (exact lengths, exact
 * opacity correction) and a clipped-away part takes no sample in any mode. Planes are texture-space
 * (a, b, c, d) keeping a u + b v + c w + d >= 0; unused slots are (0, 0, 0, 1). params.clip_box maps texture
 * space onto the kept box's unit cube (the identity without a box: the texture box, which cuts nothing). */

vec2 clip_span(Ray ray, vec2 span)
{
  for (int i = 0; i < params.clip_planes.length(); i++) {
    vec4 plane = params.clip_planes[i];
    float num = dot(plane.xyz, ray.origin_tx) + plane.w;
    float den = dot(plane.xyz, ray.dir_tx);
    float t = -num * safe_reciprocal(vec3(den)).x;
    if (den < 0.0) {
      span.y = min(span.y, t);
    }
    else {
      span.x = max(span.x, t);
    }
  }
  Ray box_ray = ray;
  box_ray.origin_tx = (params.clip_box * vec4(ray.origin_tx, 1.0)).xyz;
  box_ray.dir_tx = mat3(params.clip_box) * ray.dir_tx;
  vec2 box = ray_aabb(box_ray, vec3(0.0), vec3(1.0));
  return vec2(max(span.x, box.x), min(span.y, box.y));
}
