/* Multi-channel volumes and label maps: every component of the object is classified at the point and the
 * results mixed as one emitting and absorbing medium (docs/NUMERICS.md, "Mixtures"):
 * kappa = sum_c kappa_c, Chat = sum_c kappa_c Chat_c / kappa.
 * VOLRAY_CHANNELS2 .. 4: channel 0 is volume_tx through classify(), channels 1 .. 3 are channel<k>_tx, each in its
 * own stored units (params.channel_maps[k] = (window lo, 1 / width, LUT size, 0)) with its own LUT.
 * VOLRAY_LABELS: label_tx, never interpolated as values (core/labels.py): the nearest voxel's label, or with
 * VOLRAY_LABEL_SMOOTH the label whose trilinearly interpolated indicator is largest; its row of label_table_tx
 * (256 wide: rgb colour, a extinction). VOLRAY_LABELS_ONLY: no scalar channel (volume_tx is not read). */

#define VOLRAY_MIXTURE 1
#if defined(VOLRAY_CHANNELS4)
#  define VOLRAY_EXTRA_CHANNELS 3
#elif defined(VOLRAY_CHANNELS3)
#  define VOLRAY_EXTRA_CHANNELS 2
#elif defined(VOLRAY_CHANNELS2)
#  define VOLRAY_EXTRA_CHANNELS 1
#else
#  define VOLRAY_EXTRA_CHANNELS 0
#endif

#if VOLRAY_EXTRA_CHANNELS > 0
float fetch_channel(sampler3D tx, vec3 p_tx)
{
#  ifdef VOLRAY_MANUAL_FILTER
  ivec3 size = textureSize(tx, 0);
  vec3 p = clamp(p_tx * vec3(size) - 0.5, vec3(0.0), vec3(size - 1));
  ivec3 i0 = ivec3(floor(p));
  ivec3 i1 = min(i0 + 1, size - 1);
  vec3 w = p - vec3(i0);
  float c00 = mix(texelFetch(tx, ivec3(i0.x, i0.y, i0.z), 0).r, texelFetch(tx, ivec3(i1.x, i0.y, i0.z), 0).r, w.x);
  float c10 = mix(texelFetch(tx, ivec3(i0.x, i1.y, i0.z), 0).r, texelFetch(tx, ivec3(i1.x, i1.y, i0.z), 0).r, w.x);
  float c01 = mix(texelFetch(tx, ivec3(i0.x, i0.y, i1.z), 0).r, texelFetch(tx, ivec3(i1.x, i0.y, i1.z), 0).r, w.x);
  float c11 = mix(texelFetch(tx, ivec3(i0.x, i1.y, i1.z), 0).r, texelFetch(tx, ivec3(i1.x, i1.y, i1.z), 0).r, w.x);
  return mix(mix(c00, c10, w.y), mix(c01, c11, w.y), w.z);
#  else
  return texture(tx, p_tx).r;
#  endif
}

/* Channel k's colour and extinction for its value v (stored units), through its window and LUT. */
vec4 classify_channel_value(sampler1D lut, vec4 map, float v)
{
  float coord = (clamp((v - map.x) * map.y, 0.0, 1.0) * (map.z - 1.0) + 0.5) / map.z;
#  ifdef VOLRAY_MANUAL_FILTER
  int n = textureSize(lut, 0);
  float p = clamp(coord * float(n) - 0.5, 0.0, float(n - 1));
  int i0 = int(floor(p));
  return mix(texelFetch(lut, i0, 0), texelFetch(lut, min(i0 + 1, n - 1), 0), p - float(i0));
#  else
  return texture(lut, coord);
#  endif
}
#endif

/* The channels' values at a point: x channel 0 (classify()'s units), y .. w channels 1 .. 3 (their stored units). */
vec4 channel_values(vec3 p_tx)
{
  vec4 v = vec4(0.0);
#ifndef VOLRAY_LABELS_ONLY
  v.x = sample_volume(p_tx);
#endif
#if VOLRAY_EXTRA_CHANNELS >= 1
  v.y = fetch_channel(channel1_tx, p_tx);
#endif
#if VOLRAY_EXTRA_CHANNELS >= 2
  v.z = fetch_channel(channel2_tx, p_tx);
#endif
#if VOLRAY_EXTRA_CHANNELS >= 3
  v.w = fetch_channel(channel3_tx, p_tx);
#endif
  return v;
}

/* MIP / MinIP: each channel's colour at its own extremum, added (napari's additive blending). */
vec3 additive_colour(vec4 best)
{
  vec3 rgb = classify(best.x).rgb;
#if VOLRAY_EXTRA_CHANNELS >= 1
  rgb += classify_channel_value(channel_lut1_tx, params.channel_maps[1], best.y).rgb;
#endif
#if VOLRAY_EXTRA_CHANNELS >= 2
  rgb += classify_channel_value(channel_lut2_tx, params.channel_maps[2], best.z).rgb;
#endif
#if VOLRAY_EXTRA_CHANNELS >= 3
  rgb += classify_channel_value(channel_lut3_tx, params.channel_maps[3], best.w).rgb;
#endif
  return rgb;
}

#ifdef VOLRAY_LABELS
/* Row of a stored label texel in the label table: label - table lo, a whole number (round() removes the unorm
 * division's rounding). */
float label_row(float stored)
{
  return clamp(round(stored * params.label_map.x + params.label_map.y), 0.0, params.label_map.z - 1.0);
}

float fetch_label(vec3 p_tx)
{
  ivec3 size = textureSize(label_tx, 0);
#  ifdef VOLRAY_LABEL_SMOOTH
  vec3 p = clamp(p_tx * vec3(size) - 0.5, vec3(0.0), vec3(size - 1));
  ivec3 i0 = min(ivec3(floor(p)), max(size - 2, ivec3(0)));
  ivec3 i1 = min(i0 + 1, size - 1);
  vec3 f = p - vec3(i0);
  float rows[8];
  float weights[8];
  for (int c = 0; c < 8; c++) { /* corner bits: x = 1, y = 2, z = 4 (core/labels.smooth_labels' order) */
    bvec3 upper = bvec3((c & 1) != 0, (c & 2) != 0, (c & 4) != 0);
    rows[c] = label_row(texelFetch(label_tx, ivec3(upper.x ? i1.x : i0.x, upper.y ? i1.y : i0.y, upper.z ? i1.z : i0.z), 0).r);
    vec3 w = mix(1.0 - f, f, vec3(upper));
    weights[c] = w.x * w.y * w.z;
  }
  float best = rows[0];
  float best_score = -1.0;
  for (int c = 0; c < 8; c++) {
    float score = 0.0;
    for (int o = 0; o < 8; o++) {
      score += (rows[o] == rows[c]) ? weights[o] : 0.0;
    }
    if (score > best_score) { /* ties: the first corner */
      best_score = score;
      best = rows[c];
    }
  }
  return best;
#  else
  ivec3 i = clamp(ivec3(floor(p_tx * vec3(size))), ivec3(0), size - 1);
  return label_row(texelFetch(label_tx, i, 0).r);
#  endif
}

vec4 label_entry(float row)
{
  int i = int(row);
  return texelFetch(label_table_tx, ivec2(i % 256, i / 256), 0);
}
#endif

/* (sum kappa_c Chat_c, sum kappa_c) */
vec4 mixture_add(vec4 acc, vec4 tf)
{
  return acc + vec4(tf.rgb * tf.a, tf.a);
}

/* The mixture's colour (not premultiplied; 0 where nothing absorbs) and extinction at a point. */
vec4 classify_mixture(vec3 p_tx)
{
  vec4 v = channel_values(p_tx);
  vec4 acc = vec4(0.0);
#ifndef VOLRAY_LABELS_ONLY
  acc = mixture_add(acc, classify(v.x));
#endif
#if VOLRAY_EXTRA_CHANNELS >= 1
  acc = mixture_add(acc, classify_channel_value(channel_lut1_tx, params.channel_maps[1], v.y));
#endif
#if VOLRAY_EXTRA_CHANNELS >= 2
  acc = mixture_add(acc, classify_channel_value(channel_lut2_tx, params.channel_maps[2], v.z));
#endif
#if VOLRAY_EXTRA_CHANNELS >= 3
  acc = mixture_add(acc, classify_channel_value(channel_lut3_tx, params.channel_maps[3], v.w));
#endif
#ifdef VOLRAY_LABELS
  acc = mixture_add(acc, label_entry(fetch_label(p_tx)));
#endif
  return vec4((acc.a > 0.0) ? acc.rgb / acc.a : vec3(0.0), acc.a);
}
