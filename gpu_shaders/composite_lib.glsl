/* Segment opacity and front-to-back compositing (NUMERICS.md, docs/CONVENTIONS.md). */

/* A = 1 - exp(-x), guarded. GLSL has no expm1, and llvmpipe's exp is only absolutely
 * accurate near 1, so faint media (x << 1) use the Taylor series; x is clamped so that
 * infinite extinction gives A = 1 instead of Inf * 0. */
float segment_opacity(float x)
{
  x = clamp(x, 0.0, 80.0);
  if (x < 0.03) {
    return x * (1.0 - x * (0.5 - x * (1.0 / 6.0)));
  }
  return 1.0 - exp(-x);
}

/* Associated colours: acc.rgb is premultiplied, acc.a is the accumulated opacity. Written as
 * an accumulation of opacity, not a product of transmittances, which stalls in float32
 * over thousands of faint segments. */
void composite_front_to_back(inout vec4 acc, vec3 chat, float opacity)
{
  float w = (1.0 - acc.a) * opacity;
  acc.rgb += w * chat;
  acc.a += w;
}
