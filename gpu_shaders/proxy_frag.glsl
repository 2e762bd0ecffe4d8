/* The nearest front face's world position per pixel (w = 1 where a face was drawn). */
void main()
{
  out_hit = vec4(world_pos, 1.0);
}
