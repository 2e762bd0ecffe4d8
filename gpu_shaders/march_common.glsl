/* State every march() returns; shared by all modes. */

struct March {
  vec4 acc;       /* premultiplied colour, opacity */
  float depth;    /* world t of the first significant hit, -1 if none */
  float samples;  /* volume samples classified (jumps over empty cells are not samples) */
  bool truncated; /* stopped by the iteration cap, not by the ray's end or full opacity */
};

March march_init()
{
  return March(vec4(0.0), -1.0, 0.0, false);
}
