/* Pre-integrated segments over the full LUT (docs/CONVENTIONS.md, "Pre-integration"; the float64 replay
 * is addon/core/preintegration.py, function by function). preint_tx is N x 3 texels, N = lut_map.z, the
 * LUT's entries: row 0 the prefix integrals K (a) and Q = integral of Chat kappa (rgb) over LUT positions
 * [0, i], rounded to float32; row 1 what that rounding left; row 2 the entries (rgb = Chat, a = kappa).
 * Read with texelFetch only: no filtering, so Blender 5.0 and 5.3 compute the same. */

/* A value v's place in the table: position p in LUT cells (clamped to the LUT), its cell i and fraction f,
 * the cell's entry and slope, and the prefix integrals up to p as hi (the cell entry's row 0) + lo (row 1 plus
 * the part of the cell below p). */
struct TfPoint {
  float v;
  float p;
  int i;
  float f;
  vec4 node;  /* (Chat, kappa) at entry i */
  vec4 slope; /* entry i + 1 minus entry i */
  vec4 hi;
  vec4 lo;
};

TfPoint tf_point(float value)
{
  float n = params.lut_map.z;
  TfPoint q;
  q.v = value;
  q.p = clamp((value - params.lut_map.x) * params.lut_map.y, 0.0, 1.0) * (n - 1.0);
  q.i = min(int(floor(q.p)), int(n) - 2);
  q.f = q.p - float(q.i);
  q.node = texelFetch(preint_tx, ivec2(q.i, 2), 0);
  q.slope = texelFetch(preint_tx, ivec2(q.i + 1, 2), 0) - q.node;
  q.hi = texelFetch(preint_tx, ivec2(q.i, 0), 0);
  float f = q.f, k = q.node.a, dk = q.slope.a;
  vec3 c = q.node.rgb, dc = q.slope.rgb;
  vec4 part = f * vec4(c * k + (c * dk + dc * k) * (0.5 * f) + dc * (dk * f * f / 3.0), k + 0.5 * dk * f);
  q.lo = texelFetch(preint_tx, ivec2(q.i, 1), 0) + part;
  return q;
}

/* Means of (Chat kappa, kappa) over the fractions [x0, x1] (either order) of the cell with this entry and
 * slope: exact (products of linear functions). */
vec4 tf_cell_means(vec4 node, vec4 slope, float x0, float x1)
{
  float s = x0 + x1, s2 = x0 * x0 + x0 * x1 + x1 * x1;
  float k = node.a, dk = slope.a;
  vec3 c = node.rgb, dc = slope.rgb;
  return vec4(c * k + (c * dk + dc * k) * (0.5 * s) + dc * (dk * s2 / 3.0), k + 0.5 * dk * s);
}

/* A linear ramp of values between two points: rgb = the kappa-weighted mean of Chat, a = the mean of kappa
 * (so a ramp of length l has optical depth l * a, exactly). Within a cell or across one entry in closed form;
 * wider ramps as differences of the prefix integrals (hi and lo apart: no digits lost to the sums' size). */
vec4 tf_ramp(TfPoint a, TfPoint b)
{
  bool ordered = a.p <= b.p;
  vec4 lo_node = ordered ? a.node : b.node, lo_slope = ordered ? a.slope : b.slope;
  vec4 hi_node = ordered ? b.node : a.node, hi_slope = ordered ? b.slope : a.slope;
  float f_lo = ordered ? a.f : b.f, f_hi = ordered ? b.f : a.f;
  int cells = abs(b.i - a.i);
  vec4 mean;
  if (cells == 0) {
    mean = tf_cell_means(a.node, a.slope, a.f, b.f);
  }
  else if (cells == 1) {
    float w_lo = 1.0 - f_lo, w_hi = f_hi;
    mean = (w_lo * tf_cell_means(lo_node, lo_slope, f_lo, 1.0) + w_hi * tf_cell_means(hi_node, hi_slope, 0.0, f_hi))
           / (w_lo + w_hi);
  }
  else {
    mean = ((b.hi - a.hi) + (b.lo - a.lo)) / (b.p - a.p);
  }
  /* Values outside the LUT's range classify as its end entries (the lookup clamps): the ramp's parts out there
   * weigh in with them (the clamped points' own entries) by their share of its length, taken in values. */
  float lower = min(a.v, b.v), upper = max(a.v, b.v);
  float lut_lo = params.lut_map.x, lut_hi = params.lut_map.x + 1.0 / params.lut_map.y;
  if (lower < lut_lo || upper > lut_hi) {
    float span = upper - lower;
    float below = clamp((lut_lo - lower) / span, 0.0, 1.0), above = clamp((upper - lut_hi) / span, 0.0, 1.0);
    vec4 end = hi_node + hi_slope;
    mean = below * vec4(lo_node.rgb * lo_node.a, lo_node.a) + max(1.0 - below - above, 0.0) * mean
           + above * vec4(end.rgb * end.a, end.a);
  }
  float kappa = max(mean.a, 0.0);
  return vec4((kappa > 0.0) ? mean.rgb / kappa : lo_node.rgb, kappa);
}

/* One segment of length len cut into four linear ramps of values at its quarter points: values[j] is the field
 * at (j + 1) / 4 of the segment (its front is front's value, kept by the caller), the ramps composited front to
 * back. Returns rgb = C / A and a = the optical depth; front becomes the back's point for the next segment. */
vec4 preintegrated_quarters(inout TfPoint front, float values[4], float len)
{
  vec3 colour = vec3(0.0);
  vec3 first = vec3(0.0);
  float transmitted = 1.0, depth = 0.0;
  TfPoint a = front;
  for (int j = 0; j < 4; j++) {
    TfPoint b = tf_point(values[j]);
    vec4 piece = tf_ramp(a, b);
    float tau = piece.a * (0.25 * len);
    float opacity = segment_opacity(tau);
    colour += (transmitted * opacity) * piece.rgb;
    transmitted *= 1.0 - opacity;
    depth += tau;
    first = (j == 0) ? piece.rgb : first;
    a = b;
  }
  front = a;
  float total = segment_opacity(depth);
  return vec4((total > 0.0) ? colour / total : first, depth);
}

/* The field sampled at the segment's five quarter points (front carried over, four fetches per segment): the
 * ramps follow the trilinear field itself, kinks at voxel planes included, and stay in the values it takes
 * there (empty space stays empty for skipping). */
vec4 preintegrated_segment_sampled(inout TfPoint front, float v_q1, float v_mid, float v_q3, float v_back, float len)
{
  float values[4] = float[4](v_q1, v_mid, v_q3, v_back);
  return preintegrated_quarters(front, values, len);
}
