// The robot's supersampled window filtered down: the mean of each SUPERSAMPLE x SUPERSAMPLE block.
// The window was cleared to transparent black and the robot is opaque, so the mean is the robot's colour
// premultiplied by its coverage, blended over the background already in the frame (ONE, ONE_MINUS_SRC_ALPHA).
uniform sampler2D u_samples;
out vec4 frag;
void main() {
    ivec2 base = ivec2(gl_FragCoord.xy) * SUPERSAMPLE;
    vec4 sum = vec4(0.0);
    for (int y = 0; y < SUPERSAMPLE; ++y)
        for (int x = 0; x < SUPERSAMPLE; ++x)
            sum += texelFetch(u_samples, base + ivec2(x, y), 0);
    frag = sum / float(SUPERSAMPLE * SUPERSAMPLE);
}
