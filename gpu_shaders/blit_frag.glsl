/* Copy a frame's colour texture onto the accumulation target (with "over" blending set by the caller):
 * GPU-side compositing of several volumes, no read-back. */
void main()
{
  out_color = texelFetch(frame_tx, ivec2(gl_FragCoord.xy), 0);
}
