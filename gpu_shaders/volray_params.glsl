/* Uniform block shared by every VolRay ray-casting variant.
 * Mirrored on the CPU by addon/render/params.py (ctypes, std140); a test checks the size. */
struct VolrayParams {
  /* Ray generation, affine in NDC (x, y): computed on the CPU in float64, so the float32
   * shader never inverts a projection matrix (far/near ratios lose digits there) nor maps a point
   * by a matrix. t = 0 is each ray's point mu of the way from the near to the far plane, where
   * the central ray passes the volume's centre (render/params.py _pack_rays), so t stays small. */
  vec4 origin_ws;    /* xyz: world point at t = 0 at NDC (0, 0); w: mu */
  vec4 origin_ws_dx; /* d(origin) / d(ndc x) */
  vec4 origin_ws_dy; /* d(origin) / d(ndc y) */
  vec4 dir_origin;   /* far point - near point at NDC (0, 0), world */
  vec4 dir_dx;
  vec4 dir_dy;
  vec4 origin_tx;    /* the origin in texture space, and its derivatives */
  vec4 origin_tx_dx;
  vec4 origin_tx_dy;
  vec4 dir_tx;       /* far point - near point in texture space, and its derivatives */
  vec4 dir_tx_dx;
  vec4 dir_tx_dy;
  mat4 world_to_texture; /* inverse(texture_to_world): affine, maps into the [0, 1]^3 box */
  vec4 value_map;   /* x: scale, y: offset of the shader's value from the stored texel (pack_params: 1, 0, so
                     * values are in stored units: data = stored * plan scale + plan offset), z: LUT size */
  vec4 lut_map;     /* x: lo, y: 1 / (hi - lo) (stored units; width floored on the CPU), z: pre-integration size */
  vec4 march;       /* x: dt (world units), y: jitter on (0/1), z: early termination, w: max steps */
  vec4 frame;       /* x: width, y: height, z: jitter seed, w: depth opacity threshold */
  vec4 mode_params; /* x: isovalue (stored units), y: ambient share of shading, z: zero-gradient floor,
                     * w: largest gradient magnitude of the gradient-opacity table */
  vec4 macro;       /* xyz: macro-cell size in voxels, w: unused */
  mat4 ndc_to_world; /* inverse(projection * view): only the scene-depth feature uses it */
  vec4 occupied_lo; /* skipping: texture-space bounds of the visible macro cells */
  vec4 occupied_hi;
  vec4 volume_size; /* xyz: voxels of the whole volume (not of a brick) */
  vec4 brick_scale; /* bricked: brick texture coordinate = volume coordinate * scale + offset */
  vec4 brick_offset;
  vec4 brick_lo;    /* bricked: the cells this brick owns, in volume texture coordinates */
  vec4 brick_hi;
  vec4 clip_planes[8]; /* clipping: texture-space planes (clip_lib.glsl); 8 = core.clipping.MAX_CLIP_PLANES */
  mat4 clip_box;    /* clipping: texture space -> the crop box's unit cube */
  vec4 channel_maps[4]; /* channels (mixture_lib.glsl): [k] = channel k's window lo, 1 / width (its stored units),
                         * LUT size; [0] unused (channel 0 uses lut_map) */
  vec4 label_map;   /* labels: x, y: table row = stored * x + y (label - table lo), z: table rows */
};
