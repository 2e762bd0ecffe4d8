/* One triangle that covers the viewport; the fragment stage does all the work. */
void main()
{
  gl_Position = vec4(pos, 0.0, 1.0);
}
