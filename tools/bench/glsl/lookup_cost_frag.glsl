/* Benchmark only (tools/bench/lookup_cost.py): STEPS trilinear fetches of a volume along a ray per pixel, each
 * followed by the lookup LOOKUP names, and nothing else, so the cost of a lookup is the frame time over the
 * fetch-only frame's. Every result feeds the output, so no lookup is optimised away. The rays are straight lines
 * through the unit cube, as the renderer's are. */

void main()
{
  vec2 uv = gl_FragCoord.xy / FRAME_SIZE;
  vec3 p = vec3(uv, 0.0);
  const vec3 d = vec3(0.0013, 0.0007, 1.0 / float(STEPS));
  vec4 acc = vec4(0.0);
  float remaining = 1.0;
  float sum = 0.0;
  for (int i = 0; i < STEPS; i++) {
    float v = texture(volume_tx, p).r;
    vec3 at = p; /* the sample's point: lookups by position use it */
    p += d;
#if LOOKUP == LOOKUP_NONE
    sum += v;
#elif LOOKUP >= LOOKUP_CELL_TEXTURE_3D
    /* A macro-cell lookup (cell of the sample's point) in the storage named. */
    ivec3 cell = min(ivec3(at * vec3(CELLS)), CELLS - 1);
    int index = cell.x + CELLS.x * (cell.y + CELLS.y * cell.z);
#  if LOOKUP == LOOKUP_CELL_TEXTURE_3D
    float k = texelFetch(cell_tx, cell, 0).r * 255.0;
#  elif LOOKUP == LOOKUP_CELL_TEXTURE_1D
    vec4 texel = texelFetch(cell_words_tx, index >> 4, 0); /* 4 cells of 5 bits per float channel */
    float k = float((uint(texel[(index >> 2) & 3]) >> (5u * uint(index & 3))) & 31u);
#  elif LOOKUP == LOOKUP_CELL_STORAGE
    float k = float((cell_storage[index >> 2] >> (8u * uint(index & 3))) & 255u);
#  elif LOOKUP == LOOKUP_CELL_UNIFORM
    float k = float((cell_block.words[index >> 4][(index >> 2) & 3] >> (8u * uint(index & 3))) & 255u);
#  endif
    sum += v + k;
#else
    /* A LUT lookup of the sample's value, linearly interpolated (none: the value itself), then composited. */
    float x = clamp(v, 0.0, 1.0) * float(LUT_SIZE - 1);
#  if LOOKUP == LOOKUP_LUT_NONE
    vec4 tf = vec4(v);
#  elif LOOKUP == LOOKUP_LUT_TEXTURE
    vec4 tf = texture(lut_tx, (x + 0.5) / float(LUT_SIZE));
#  else
    int e = min(int(x), LUT_SIZE - 2);
#    if LOOKUP == LOOKUP_LUT_TEXEL_FETCH
    vec4 tf = mix(texelFetch(lut_tx, e, 0), texelFetch(lut_tx, e + 1, 0), x - float(e));
#    else
    vec4 tf = mix(lut_block.entries[e], lut_block.entries[e + 1], x - float(e));
#    endif
#  endif
    float w = remaining * (1.0 - exp(-0.01 * tf.a));
    acc += vec4(w * tf.rgb, w);
    remaining -= w;
#endif
  }
  out_color = acc + vec4(sum * 1e-30);
}
