/* Opaque scene meshes in the final render (and their depth for the viewport overlay): world-space
 * triangles, the camera's view-projection. */
void main()
{
  world_normal = normal;
  gl_Position = view_projection * vec4(pos, 1.0);
}
