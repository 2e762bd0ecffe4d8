/* Opacity modulation by gradient magnitude (compiled in only when the TF has it): a table of
 * factors over |grad v| in [0, g_max] (stored units per world unit: pack_params converts g_max), constant
 * beyond; the factor scales the extinction. */

float gradient_opacity_factor(float magnitude)
{
  int n = textureSize(gradient_tx, 0);
  float g_max = params.mode_params.w;
  float p = clamp(magnitude / g_max, 0.0, 1.0) * float(n - 1);
  int i0 = int(floor(p));
  return mix(texelFetch(gradient_tx, i0, 0).r, texelFetch(gradient_tx, min(i0 + 1, n - 1), 0).r, p - float(i0));
}
