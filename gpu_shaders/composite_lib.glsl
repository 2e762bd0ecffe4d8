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

/* Front-to-back compositing of associated colours (premultiplied rgb, opacity), in registers,
 * written as an accumulation of opacity, not a product of transmittances (which stalls in float32
 * over thousands of faint segments), and summed in two levels so that it does not drift either:
 * each segment adds into `block` (a plain float32 sum of at most COMPOSITE_BLOCK segments), and
 * every COMPOSITE_BLOCK steps the block is folded into the total `acc` (composite_fold).
 * `remaining` is the transmittance 1 - acc.a in front of the block, kept from the last fold.
 * One plain sum over 64,000 faint segments drifts by up to 8e-4 (relative); the two levels keep
 * it below 1e-6 at about 5 % of the march's time on llvmpipe, where per-segment Kahan sums (with
 * `precise`) cost 8 %: docs/DECISIONS.md. The caller starts with block = vec4(0) and
 * remaining = 1 - acc.a (acc = 0, or a crop box's earlier piece), folds when its loop step count is
 * a multiple of COMPOSITE_BLOCK (a block then holds at most that many segments), and folds once
 * more at the end. */
#define COMPOSITE_BLOCK 64

void composite_front_to_back(float remaining, inout vec4 block, vec3 chat, float opacity)
{
  float w = (remaining - block.a) * opacity;
  block.rgb += w * chat;
  block.a += w;
}

void composite_fold(inout vec4 acc, inout vec4 block, inout float remaining)
{
  acc += block;
  block = vec4(0.0);
  remaining = 1.0 - acc.a;
}
