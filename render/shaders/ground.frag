// The ground is flat: its normal is +z, so the lighting is a constant but for the shadow.
// SHADOWED is 1 for the patch the shadow map covers and 0 elsewhere, where nothing can be in shadow.
// FOGGED is 0 when the CPU found all of this draw's ground nearer than FOG_START_M (no fog at all there).
in vec3 v_world;
out vec4 frag;
const float CHECKER = float(CHECKER_M);

// box-filtered checker: 0 or 1 per square, grey where a pixel covers many squares
float checker(vec2 p) {
    vec2 w = fwidth(p) + 1e-4;
    vec2 i = 2.0 * (abs(fract((p - 0.5 * w) * 0.5) - 0.5) - abs(fract((p + 0.5 * w) * 0.5) - 0.5)) / w;
    return 0.5 - 0.5 * i.x * i.y;
}

void main() {
    vec3 albedo = mix(vec3(0.56, 0.58, 0.54), vec3(0.30, 0.33, 0.30), checker(v_world.xy / CHECKER));
#if SHADOWED
    float light = lit_fraction(v_world, 0.0015);
#else
    float light = 1.0;
#endif
    vec3 colour = albedo * (SKY_AMBIENT + SUN * u_sun.z * light);
#if FOGGED
    colour = mix(colour, u_horizon, smoothstep(FOG_START_M, FOG_END_M, distance(u_eye, v_world)));
#endif
    frag = vec4(display(colour), 1.0);
}
