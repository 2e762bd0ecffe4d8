/* Composite mode: emission-absorption, front to back, exact segment lengths.
 * march_begin: the first front value (pre-integration); bricks and skipping clip seg.t_end and
 *   jump to the first segment that can contribute; false if the ray misses them.
 * march_segment: classify the segment (plain: at its midpoint), composite it; skipping passes over empty macro
 *   cells and takes the segment that leaves them in the same call (STEP_JUMPED only where that passes t_end),
 *   STEP_DONE at the early-termination opacity. m.depth = front of the segment where the
 *   opacity first reaches the depth threshold.
 * march_end: the last fold of the two-level sums (composite_lib.glsl) into m.acc.
 * Variants: VOLRAY_PREINTEGRATED (each segment from the field at its five quarter points over the full LUT:
 * preint_lib.glsl), VOLRAY_SKIPPING (with
 * VOLRAY_PROXY_START), VOLRAY_SHADING, VOLRAY_GRADIENT_OPACITY, VOLRAY_BRICKED, VOLRAY_MIXTURE (channels and labels:
 * mixture_lib.glsl, plain sampling only). */

struct MarchState {
  float value_front;    /* the segment's front value, kept only when pre-integrating */
  float occupied_until; /* skipping: the current occupied macro cell ends here */
#ifdef VOLRAY_SKIPPING
  MacroWalk walk;       /* skipping: the ray's cell-lookup constants */
  bool ahead_empty;     /* skipping: the lookup of the current front's cell (made one segment ahead), */
  float ahead_exit;     /* and where the ray leaves it (or the empty cube around it) */
#endif
  vec4 block;           /* segments not yet folded into m.acc (composite_lib.glsl) */
  float remaining;      /* transmittance in front of the block: 1 - m.acc.a */
#ifdef VOLRAY_PREINTEGRATED
  TfPoint front_point;  /* the front value's place in the pre-integration table */
#endif
};

/* segment_jump, with the new front's value where pre-integration needs it. */
bool jump_to_boundary(Ray ray, int k_front, inout Segment seg, inout MarchState state)
{
  if (!segment_jump(seg, k_front)) {
    return false;
  }
#ifdef VOLRAY_PREINTEGRATED
  state.value_front = sample_volume(ray_point(ray, seg.front));
  state.front_point = tf_point(state.value_front);
#endif
  return true;
}

bool march_begin(Ray ray, inout Segment seg, out MarchState state, inout March m)
{
  state.value_front = 0.0;
  state.occupied_until = -1.0;
  state.block = vec4(0.0);
  state.remaining = 1.0 - m.acc.a; /* a later piece resumes behind the earlier ones */
#ifdef VOLRAY_PREINTEGRATED
  state.value_front = sample_volume(ray_point(ray, seg.front));
  state.front_point = tf_point(state.value_front);
#endif
#ifdef VOLRAY_BRICKED
  /* This brick integrates exactly the segments whose front lies in the cells it owns, on the
   * whole volume's segment grid; neighbours compute the same shared-face t bit for bit, so
   * every segment is integrated once. Segment backs may reach into the next brick's cells
   * (loaded as overlap). */
  vec2 owned = ray_aabb(ray, params.brick_lo.xyz, params.brick_hi.xyz);
  if (!(owned.x < owned.y)) {
    return false;
  }
  seg.t_end = min(seg.span.y, owned.y);
  if (owned.x > seg.span.x) {
    jump_to_boundary(ray, segment_boundary_at_or_after(seg, owned.x), seg, state);
  }
#endif
#ifdef VOLRAY_SKIPPING
  /* Outside the bounds of the visible cells every segment is empty: start at the last boundary
   * before them and stop after them (backs still clamp to span.y, so lengths stay exact). */
  vec2 visible = ray_aabb(ray, params.occupied_lo.xyz, params.occupied_hi.xyz);
  if (!(visible.x < visible.y)) {
    return false;
  }
  seg.t_end = min(seg.t_end, visible.y);
  float t_visible = visible.x;
  state.walk = macro_walk(ray);
#  ifdef VOLRAY_PROXY_START
  float cell_exit_unused;
  if (macro_cell_empty(state.walk, max(seg.front, visible.x), cell_exit_unused)) {
    /* The ray starts in empty space: its first visible cell is the nearest proxy face. Where
     * the proxy drew nothing (a sliver between pixel centres), march as without it. */
    t_visible = max(t_visible, proxy_start_t(ray, seg.dt));
  }
#  endif
  jump_to_boundary(ray, segment_boundary_before(seg, t_visible), seg, state);
  state.ahead_empty = macro_cell_empty(state.walk, seg.front, state.ahead_exit);
#endif
  return true;
}

int march_segment(Ray ray, inout Segment seg, inout MarchState state, inout March m)
{
#ifdef VOLRAY_SKIPPING
  /* The front's cell was looked up by the segment before (at its back), so this segment's sample does not wait
   * for the fetch: on llvmpipe every lane runs every instruction of the loop whether its branch is taken or not,
   * and the lookup made here cost 55 % of a plain segment, made ahead 33 % (tools/bench/skipping_speed.py). */
  if (seg.front >= state.occupied_until) {
    if (state.ahead_empty) {
      /* The segments wholly inside the empty cells contribute exactly nothing. The one that leaves them is taken
       * in this same call (its front is still inside them, so a call of its own would only find that out again):
       * a jump costs no iteration of its own. */
      if (jump_to_boundary(ray, segment_boundary_before(seg, state.ahead_exit), seg, state)) {
        if (!(seg.front < seg.t_end)) {
          return STEP_JUMPED;
        }
        seg.back = min(segment_boundary(seg, seg.k), seg.span.y); /* as segment_next takes it */
      }
    }
    else {
      state.occupied_until = state.ahead_exit;
    }
  }
  if (seg.back >= state.occupied_until) { /* the next front leaves the occupied cell: look its cell up now */
    state.ahead_empty = macro_cell_empty(state.walk, seg.back, state.ahead_exit);
  }
#endif
  float len = seg.back - seg.front;
  /* Plain sampling takes the segment's value at its midpoint (second order in dt, exact lengths;
   * partial first and last segments use their own midpoints), and so does the gradient. */
  float t_mid = 0.5 * (seg.front + seg.back);
#ifdef VOLRAY_PREINTEGRATED
  /* The field at the segment's quarter points (its front carried over): four linear pieces through its own values
   * follow the kinks trilinear reconstruction has at every plane of voxel centres (preint_lib.glsl). */
  float value_q1 = sample_volume(ray_point(ray, seg.front + 0.25 * len));
  float value_mid = sample_volume(ray_point(ray, t_mid));
  float value_q3 = sample_volume(ray_point(ray, seg.front + 0.75 * len));
  float value_back = sample_volume(ray_point(ray, seg.back));
  vec4 chat_tau = preintegrated_segment_sampled(state.front_point, value_q1, value_mid, value_q3, value_back, len);
  float optical_depth = chat_tau.a;
  vec3 chat = chat_tau.rgb;
  state.value_front = value_back;
#elif defined(VOLRAY_MIXTURE)
  vec4 tf = classify_mixture(ray_point(ray, t_mid)); /* channels and labels mixed: mixture_lib.glsl */
  float optical_depth = tf.a * len;
  vec3 chat = tf.rgb;
#else
  vec4 tf = classify(sample_volume(ray_point(ray, t_mid)));
  float optical_depth = tf.a * len;
  vec3 chat = tf.rgb;
#endif
#if defined(VOLRAY_SHADING) || defined(VOLRAY_GRADIENT_OPACITY)
  /* The gradient (6 fetches) only where the segment is visible at all. */
  if (optical_depth > 0.0) {
    vec3 gradient = world_gradient(ray_point(ray, t_mid));
#  ifdef VOLRAY_GRADIENT_OPACITY
    optical_depth *= gradient_opacity_factor(length(gradient));
#  endif
#  ifdef VOLRAY_SHADING
    chat *= headlight(gradient, ray.dir_ws);
#  endif
  }
#endif
  composite_front_to_back(state.remaining, state.block, chat, segment_opacity(optical_depth));
  if ((seg.steps & (COMPOSITE_BLOCK - 1)) == 0) { /* steps count jumps too: at most 64 segments a block */
    composite_fold(m.acc, state.block, state.remaining);
  }
  float opacity = m.acc.a + state.block.a;
  if (!(m.depth > NO_DEPTH) && opacity >= params.frame.w) {
    m.depth = seg.front;
  }
  return (opacity >= params.march.z) ? STEP_DONE : STEP_NEXT;
}

void march_end(Ray ray, Segment seg, MarchState state, inout March m)
{
  composite_fold(m.acc, state.block, state.remaining);
}
