/* Pre-integrated segments: table[back][front] holds rgb = C / A and a = tau for length dt,
 * over the LUT's positions, sampled bilinearly (docs/CONVENTIONS.md). */

vec4 preintegrated_segment(float value_front, float value_back)
{
  float n = params.lut_map.z;
  return texture(preint_tx, vec2(table_coord(value_front, n), table_coord(value_back, n)));
}
