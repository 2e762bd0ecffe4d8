/* Object-order empty-space skipping: the faces around the visible macro cells, in world space. */
void main()
{
  world_pos = pos;
  gl_Position = view_projection * vec4(pos, 1.0);
}
