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
/* Whether a texture-space point lies in the crop box, its faces grown by VOLRAY_CROP_FACE_TOLERANCE of its edges
 * (core.clipping.CROP_FACE_TOLERANCE). */
bool in_crop_box(vec3 p_tx)
{
  vec3 q = (params.clip_box * vec4(p_tx, 1.0)).xyz;
  return all(greaterThanEqual(q, vec3(-VOLRAY_CROP_FACE_TOLERANCE))) &&
         all(lessThanEqual(q, vec3(1.0 + VOLRAY_CROP_FACE_TOLERANCE)));
}

/* The span's pieces outside the crop box's chord, as core.clipping.crop_gap and split_interval cut them: the first
 * ends at the chord's entry, the second starts at its exit; without an overlap the first is the whole span, the
 * second empty. Where the span enters (leaves) inside the box, a box sharing the volume's faces, the chord is taken
 * to reach the span's end, so rounding leaves no sliver there (MIP and MinIP would draw it as a full pixel). */
void split_at_crop_gap(Ray ray, vec2 span, out vec2 first, out vec2 second)
{
  vec2 gap = crop_chord(ray);
  if (gap.x < gap.y) {
    gap.x = in_crop_box(ray_point(ray, span.x)) ? min(gap.x, span.x) : gap.x;
    gap.y = in_crop_box(ray_point(ray, span.y)) ? max(gap.y, span.y) : gap.y;
  }
  bool cuts = gap.x < gap.y && gap.x < span.y && gap.y > span.x;
  first = vec2(span.x, cuts ? min(span.y, gap.x) : span.y);
  second = vec2(cuts ? max(span.x, gap.y) : span.y, span.y);
}
#endif
