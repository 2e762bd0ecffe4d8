/* Workbench-like studio shading, documented in docs/CONVENTIONS.md: the material's base colour lit by a
 * headlight, ambient + (1 - ambient) |n . v|, two-sided (|.|: imported meshes often have mixed winding).
 * Opaque: alpha 1 where a face is drawn. */
void main()
{
  vec3 n = normalize(world_normal);
  float lit = shading.y + (1.0 - shading.y) * abs(dot(n, view_dir.xyz));
  out_color = vec4(base_color.rgb * lit, 1.0);
}
