/* Sampling and classification: stored texel -> data units -> TF colour and extinction. */

#ifdef VOLRAY_MANUAL_FILTER
/* Blender 5.0's Python API cannot turn on a texture's linear filtering, so the filters are
 * written out exactly as GL_LINEAR with clamp to edge defines them (docs/CONVENTIONS.md). */
float fetch_volume(vec3 p_tx)
{
  ivec3 size = textureSize(volume_tx, 0);
  vec3 p = clamp(p_tx * vec3(size) - 0.5, vec3(0.0), vec3(size - 1));
  ivec3 i0 = ivec3(floor(p));
  ivec3 i1 = min(i0 + 1, size - 1);
  vec3 w = p - vec3(i0);
  float c00 = mix(texelFetch(volume_tx, ivec3(i0.x, i0.y, i0.z), 0).r, texelFetch(volume_tx, ivec3(i1.x, i0.y, i0.z), 0).r, w.x);
  float c10 = mix(texelFetch(volume_tx, ivec3(i0.x, i1.y, i0.z), 0).r, texelFetch(volume_tx, ivec3(i1.x, i1.y, i0.z), 0).r, w.x);
  float c01 = mix(texelFetch(volume_tx, ivec3(i0.x, i0.y, i1.z), 0).r, texelFetch(volume_tx, ivec3(i1.x, i0.y, i1.z), 0).r, w.x);
  float c11 = mix(texelFetch(volume_tx, ivec3(i0.x, i1.y, i1.z), 0).r, texelFetch(volume_tx, ivec3(i1.x, i1.y, i1.z), 0).r, w.x);
  return mix(mix(c00, c10, w.y), mix(c01, c11, w.y), w.z);
}

vec4 fetch_lut(float coord)
{
  int n = textureSize(lut_tx, 0);
  float p = clamp(coord * float(n) - 0.5, 0.0, float(n - 1));
  int i0 = int(floor(p));
  return mix(texelFetch(lut_tx, i0, 0), texelFetch(lut_tx, min(i0 + 1, n - 1), 0), p - float(i0));
}
#else
float fetch_volume(vec3 p_tx)
{
  return texture(volume_tx, p_tx).r; /* hardware trilinear, clamp to edge */
}

vec4 fetch_lut(float coord)
{
  return texture(lut_tx, coord);
}
#endif

/* p_tx is in the whole volume's texture space; a brick's texture covers part of it. */
float sample_volume(vec3 p_tx)
{
#ifdef VOLRAY_BRICKED
  p_tx = p_tx * params.brick_scale.xyz + params.brick_offset.xyz;
#endif
  /* Unorm formats return [0, 1], mapped back to data units exactly. */
  return fetch_volume(p_tx) * params.value_map.x + params.value_map.y;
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
  return fetch_lut(lut_coord(value));
}
