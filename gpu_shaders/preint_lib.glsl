/* Pre-integrated segments: table[back][front] holds rgb = C / A and a = tau for length dt,
 * over the LUT's positions, sampled bilinearly (docs/CONVENTIONS.md). */

vec4 preintegrated_segment(float value_front, float value_back)
{
  float n = params.lut_map.z;
  vec2 coord = vec2(table_coord(value_front, n), table_coord(value_back, n));
#ifdef VOLRAY_MANUAL_FILTER
  vec2 p = clamp(coord * n - 0.5, vec2(0.0), vec2(n - 1.0));
  ivec2 i0 = ivec2(floor(p));
  ivec2 i1 = min(i0 + 1, ivec2(int(n) - 1));
  vec2 w = p - vec2(i0);
  vec4 top = mix(texelFetch(preint_tx, i0, 0), texelFetch(preint_tx, ivec2(i1.x, i0.y), 0), w.x);
  vec4 bottom = mix(texelFetch(preint_tx, ivec2(i0.x, i1.y), 0), texelFetch(preint_tx, i1, 0), w.x);
  return mix(top, bottom, w.y);
#else
  return texture(preint_tx, coord);
#endif
}
