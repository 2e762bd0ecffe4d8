/* Clip planes and the crop box (VOLRAY_CLIPPING; addon/core/clipping.py replays it in float64): the ray's
 * interval is cut before the march, so the segments start and end exactly at the cuts (exact lengths, exact
 * opacity correction) and a clipped-away part takes no sample in any mode. Planes are texture-space
 * (a, b, c, d) keeping a u + b v + c w + d >= 0; unused slots are (0, 0, 0, 1). params.clip_box maps texture
 * space onto the crop box's unit cube (the identity without a box: the texture box, which cuts nothing).
 * VOLRAY_CROP_OUTSIDE: the box keeps its outside; clip_span leaves it out and crop_gap gives its chord, which
 * main() takes out of the span (two pieces, marched one after the other into one result). */

/* The ray's chord of the crop box (empty where .x >= .y). */
vec2 crop_chord(Ray ray)
{
  Ray box_ray = ray;
  box_ray.origin_tx = (params.clip_box * vec4(ray.origin_tx, 1.0)).xyz;
  box_ray.dir_tx = mat3(params.clip_box) * ray.dir_tx;
  return ray_aabb(box_ray, vec3(0.0), vec3(1.0));
}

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
#ifdef VOLRAY_CROP_OUTSIDE
  return span;
#else
  vec2 box = crop_chord(ray);
  return vec2(max(span.x, box.x), min(span.y, box.y));
#endif
}

#ifdef VOLRAY_CROP_OUTSIDE
/* The span's pieces outside the crop box's chord, as core.clipping.split_interval cuts them: the first ends at
 * the chord's entry, the second starts at its exit; without an overlap the first is the whole span, the second
 * empty. */
void split_at_crop_gap(Ray ray, vec2 span, out vec2 first, out vec2 second)
{
  vec2 gap = crop_chord(ray);
  bool cuts = gap.x < gap.y && gap.x < span.y && gap.y > span.x;
  first = vec2(span.x, cuts ? min(span.y, gap.x) : span.y);
  second = vec2(cuts ? max(span.x, gap.y) : span.y, span.y);
}
#endif
