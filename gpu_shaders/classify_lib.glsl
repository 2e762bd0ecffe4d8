/* Sampling and classification: stored texel -> data units -> TF colour and extinction. */

float sample_volume(vec3 p_tx)
{
  /* Hardware trilinear, clamp to edge; unorm formats return [0, 1], mapped back exactly. */
  return texture(volume_tx, p_tx).r * params.value_map.x + params.value_map.y;
}

/* rgb: linear colour (not premultiplied), a: extinction per world unit. */
vec4 classify(float value)
{
  float n = params.value_map.z;
  float t = clamp((value - params.lut_map.x) * params.lut_map.y, 0.0, 1.0);
  return texture(lut_tx, (t * (n - 1.0) + 0.5) / n);
}
