/* Gradient of the reconstructed field and headlight shading (compiled in only when used). */

/* World-space gradient by central differences one voxel apart (anisotropic spacing and any
 * object transform: the texture-space gradient is mapped by the inverse transpose). */
vec3 world_gradient(vec3 p_tx)
{
  vec3 h = 1.0 / params.volume_size.xyz; /* one voxel of the whole volume (bricks included) */
  vec3 g_tx = vec3(sample_volume(p_tx + vec3(h.x, 0.0, 0.0)) - sample_volume(p_tx - vec3(h.x, 0.0, 0.0)),
                   sample_volume(p_tx + vec3(0.0, h.y, 0.0)) - sample_volume(p_tx - vec3(0.0, h.y, 0.0)),
                   sample_volume(p_tx + vec3(0.0, 0.0, h.z)) - sample_volume(p_tx - vec3(0.0, 0.0, h.z))) /
              (2.0 * h);
  /* d(value)/d(world) = inverse(J)^T d(value)/d(tex), J = mat3(texture_to_world). */
  return transpose(mat3(params.world_to_texture)) * g_tx;
}

/* Two-sided headlight; a zero gradient (flat region) gets no shading term, never NaN. */
float headlight(vec3 gradient_ws, vec3 view_dir_ws)
{
  float len = length(gradient_ws);
  if (!(len > params.mode_params.z)) {
    return 1.0;
  }
  float ambient = params.mode_params.y;
  return ambient + (1.0 - ambient) * abs(dot(gradient_ws / len, view_dir_ws));
}
