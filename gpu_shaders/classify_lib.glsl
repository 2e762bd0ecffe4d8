/* Sampling and classification: stored texel -> data units -> TF colour and extinction. */

float sample_volume(vec3 p_tx)
{
  /* Hardware trilinear, clamp to edge; unorm formats return [0, 1], mapped back exactly. */
  return texture(volume_tx, p_tx).r * params.value_map.x + params.value_map.y;
}

/* Position of a data value on the texel centres of a table of n entries spanning the LUT
 * domain (entries at lo + i / (n - 1) * width). */
float table_coord(float value, float n)
{
  float t = clamp((value - params.lut_map.x) * params.lut_map.y, 0.0, 1.0);
  return (t * (n - 1.0) + 0.5) / n;
}

float lut_coord(float value)
{
  return table_coord(value, params.value_map.z);
}

/* rgb: linear colour (not premultiplied), a: extinction per world unit. */
vec4 classify(float value)
{
  return texture(lut_tx, lut_coord(value));
}
