/* Composite mode: emission-absorption, front to back, exact segment lengths.
 * Segments are cut at span.x + (k + jitter) * dt (docs/CONVENTIONS.md). Variants:
 * VOLRAY_PREINTEGRATED (table over front/back values), VOLRAY_SKIPPING, VOLRAY_SHADING. */

/* Move the march ahead to the segment that starts at boundary k_front, if that is ahead. The
 * callers guarantee the segments passed over contribute nothing (another brick's, or empty). */
void jump_to_boundary(Ray ray, int k_front, float span_start, float dt, float jitter, inout int k,
                      inout float seg_front, inout float value_front)
{
  if (k_front < k) {
    return;
  }
  k = k_front + 1;
  seg_front = span_start + (float(k_front) + jitter) * dt;
#ifdef VOLRAY_PREINTEGRATED
  value_front = sample_volume(ray_point(ray, seg_front));
#endif
}

March march(Ray ray, vec2 span, float jitter)
{
  float dt = params.march.x;
  int max_iterations = int(params.march.w);
  March m = march_init();
  int k = (jitter > 0.0) ? 0 : 1; /* index of the current segment's back boundary */
  float seg_front = span.x;
  float value_front = 0.0; /* the segment's front value, kept only when pre-integrating */
#ifdef VOLRAY_PREINTEGRATED
  value_front = sample_volume(ray_point(ray, seg_front));
#endif
  int iterations = 0;
  float t_end = span.y;
#ifdef VOLRAY_BRICKED
  /* This brick integrates exactly the segments whose front lies in the cells it owns, on the
   * whole volume's segment grid; neighbours compute the same shared-face t bit for bit, so
   * every segment is integrated once. Segment backs may reach into the next brick's cells
   * (loaded as overlap). */
  vec2 owned = ray_aabb(ray, params.brick_lo.xyz, params.brick_hi.xyz);
  if (!(owned.x < owned.y)) {
    return m;
  }
  t_end = min(span.y, owned.y);
  if (owned.x > span.x) {
    jump_to_boundary(ray, first_boundary_at_or_after(owned.x, span.x, dt, jitter), span.x, dt, jitter, k,
                     seg_front, value_front);
  }
#endif
#ifdef VOLRAY_SKIPPING
  float occupied_until = -1.0; /* the current occupied macro cell ends here */
  /* Outside the bounds of the visible cells every segment is empty: start at the last boundary
   * before them and stop after them (seg_back still clamps to span.y, so lengths stay exact). */
  vec2 visible = ray_aabb(ray, params.occupied_lo.xyz, params.occupied_hi.xyz);
  if (!(visible.x < visible.y)) {
    return m;
  }
  t_end = min(t_end, visible.y);
  float t_visible = visible.x;
#  ifdef VOLRAY_PROXY_START
  float cell_exit_unused;
  if (macro_cell_empty(ray, max(seg_front, visible.x), cell_exit_unused)) {
    /* The ray starts in empty space: its first visible cell is the nearest proxy face. Where
     * the proxy drew nothing (a sliver between pixel centres), march as without it. */
    t_visible = max(t_visible, proxy_start_t(ray, dt));
  }
#  endif
  jump_to_boundary(ray, boundary_before(t_visible, span.x, dt, jitter), span.x, dt, jitter, k, seg_front,
                   value_front);
#endif
  while (seg_front < t_end) {
    if (iterations >= max_iterations) {
      m.truncated = true;
      break;
    }
    iterations++;
#ifdef VOLRAY_SKIPPING
    if (seg_front >= occupied_until) {
      float cell_exit;
      if (macro_cell_empty(ray, seg_front, cell_exit)) {
        int k_before = k;
        jump_to_boundary(ray, boundary_before(cell_exit, span.x, dt, jitter), span.x, dt, jitter, k, seg_front,
                         value_front);
        if (k != k_before) {
          continue;
        }
      }
      else {
        occupied_until = cell_exit;
      }
    }
#endif
    /* Recomputed from k, not accumulated, so float32 drift never grows along the ray. */
    float seg_back = min(span.x + (float(k) + jitter) * dt, span.y);
    float len = seg_back - seg_front;
#ifdef VOLRAY_PREINTEGRATED
    float value_back = sample_volume(ray_point(ray, seg_back));
    vec4 seg = preintegrated_segment(value_front, value_back);
    float optical_depth = seg.a * (len / dt);
    vec3 chat = seg.rgb;
    value_front = value_back;
#else
    vec4 tf = classify(sample_volume(ray_point(ray, seg_front)));
    float optical_depth = tf.a * len;
    vec3 chat = tf.rgb;
#endif
#if defined(VOLRAY_SHADING) || defined(VOLRAY_GRADIENT_OPACITY)
    /* The gradient (6 fetches) only where the segment is visible at all. */
    if (optical_depth > 0.0) {
      vec3 gradient = world_gradient(ray_point(ray, seg_front));
#  ifdef VOLRAY_GRADIENT_OPACITY
      optical_depth *= gradient_opacity_factor(length(gradient));
#  endif
#  ifdef VOLRAY_SHADING
      chat *= headlight(gradient, ray.dir_ws);
#  endif
    }
#endif
    float opacity = segment_opacity(optical_depth);
    composite_front_to_back(m.acc, chat, opacity);
    m.samples += 1.0;
    if (m.depth < 0.0 && m.acc.a >= params.frame.w) {
      m.depth = seg_front;
    }
    k++;
    seg_front = seg_back;
    if (m.acc.a >= params.march.z) {
      break;
    }
  }
  return m;
}
