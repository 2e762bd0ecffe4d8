/* The march skeleton every mode shares: the result (March), the segment cursor (Segment) and
 * what a mode's phases tell the loop. The loop itself is march() in main_frag.glsl:
 *
 *   bool march_begin(Ray ray, inout Segment seg, out MarchState state, inout March m)
 *     First sample, clipping of seg.t_end, jumps ahead (segment_jump); false: nothing to march. A later piece
 *     of the ray (m.pieces > 0: a crop box kept outside) resumes from m: acc, depth and carry.
 *   int march_segment(Ray ray, inout Segment seg, inout MarchState state, inout March m)
 *     One segment [seg.front, seg.back]: classify and accumulate; returns STEP_NEXT, STEP_DONE
 *     (the ray's result is final) or STEP_JUMPED (the mode moved the cursor: no sample taken).
 *   void march_end(Ray ray, Segment seg, MarchState state, inout March m)
 *     The result from the state (always called, also when march_begin returned false), and m.carry for a
 *     later piece; m.done where nothing behind can change the result.
 *
 * A mode's march_*.glsl defines MarchState and those three functions, nothing of the loop.
 * Segments are cut at seg.span.x + (k + jitter) * dt (docs/CONVENTIONS.md). */

/* March.depth where nothing was hit (t may be negative: rays start at the near plane, t_near <= 0). */
#define NO_DEPTH -3.0e38

struct March {
  vec4 acc;       /* premultiplied colour, opacity */
  float depth;    /* the ray's t at the first significant hit, NO_DEPTH if none */
  float samples;  /* segments marched (jumps over empty cells are not samples) */
  bool truncated; /* stopped by the iteration cap, not by the ray's end or full opacity */
  bool done;      /* the result is final (full opacity, surface found): later pieces are not marched */
  int steps;      /* iterations of the pieces marched so far */
  int pieces;     /* pieces marched so far: a later one (crop box kept outside) resumes from this result */
  vec4 carry;     /* what a mode resumes from besides acc and depth: its extremum, or its integral and length */
};

March march_init()
{
  return March(vec4(0.0), NO_DEPTH, 0.0, false, false, 0, 0, vec4(0.0));
}

#define STEP_NEXT 0   /* the segment is done: go on to the next one */
#define STEP_DONE 1   /* the ray's result is final (full opacity, surface found): stop */
#define STEP_JUMPED 2 /* segment_jump moved the cursor ahead: march on from where it stands */

struct Segment {
  vec2 span;      /* the ray's interval in the box; backs are clamped to span.y */
  float t_end;    /* the march stops when a front reaches it: span.y, or less (brick, visible cells) */
  float dt;       /* step, world units */
  float jitter;   /* [0, 1): offset of the boundaries, in steps */
  int k;          /* index of the current segment's back boundary */
  float front;    /* the current segment [front, back] */
  float back;
  int steps;      /* iterations taken, jumps included */
  int max_steps;
  bool truncated; /* the cap ended the march */
};

/* The first segment starts at span.x; its back is boundary 0, or 1 without jitter (boundary 0
 * is then span.x itself). */
Segment segment_begin(vec2 span, float jitter)
{
  int k = (jitter > 0.0) ? 0 : 1;
  return Segment(span, span.y, params.march.x, jitter, k, span.x, span.x, 0, int(params.march.w), false);
}

/* World t of boundary k. Recomputed from k, not accumulated, so float32 drift never grows along
 * the ray, and every brick of a volume computes the same t bit for bit. */
float segment_boundary(Segment seg, int k)
{
  return seg.span.x + (float(k) + seg.jitter) * seg.dt;
}

/* Smallest k whose boundary is at or after t, exact in float32 (brick starts). */
int segment_boundary_at_or_after(Segment seg, float t)
{
  int k = max(int(ceil((t - seg.span.x) / seg.dt - seg.jitter)), 0);
  while (segment_boundary(seg, k) < t) {
    k++;
  }
  while (k > 0 && segment_boundary(seg, k - 1) >= t) {
    k--;
  }
  return k;
}

/* Index of the last boundary at or before t (empty-space jumps: the segments before it lie
 * wholly before t). */
int segment_boundary_before(Segment seg, float t)
{
  return int(floor((t - seg.span.x) / seg.dt - seg.jitter));
}

/* Take the next segment: false at the march's end or at the cap. llvmpipe silently ends a
 * shader invocation after 65,535 loop iterations in total, so the cap (max_steps, at most
 * 65,000: pack_params) is explicit and a ray it ends is counted as truncated, never lost. */
bool segment_next(inout Segment seg)
{
  if (!(seg.front < seg.t_end)) {
    return false;
  }
  if (seg.steps >= seg.max_steps) {
    seg.truncated = true;
    return false;
  }
  seg.steps++;
  seg.back = min(segment_boundary(seg, seg.k), seg.span.y);
  return true;
}

/* The current segment is done: its back is the next one's front. */
void segment_advance(inout Segment seg)
{
  seg.k++;
  seg.front = seg.back;
}

/* Move the cursor ahead to the segment that starts at boundary k_front, if that is ahead; true
 * if it moved. The caller guarantees the segments passed over contribute nothing. */
bool segment_jump(inout Segment seg, int k_front)
{
  if (k_front < seg.k) {
    return false;
  }
  seg.k = k_front + 1;
  seg.front = segment_boundary(seg, k_front);
  return true;
}
