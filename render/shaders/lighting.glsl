// Shared by the robot and the ground: the sun, the sun's filtered shadow and the display transfer
// (after frame.glsl).
uniform sampler2DShadow u_shadow;
uniform vec3 u_sun;
uniform vec3 u_horizon;
const float SHADOW_TEXEL = 1.0 / float(SHADOW_MAP_SIZE);
const vec3 SKY_AMBIENT = vec3(0.38, 0.42, 0.50);
const vec3 GROUND_AMBIENT = vec3(0.22, 0.20, 0.18);
const float SUN = 0.95;

float lit_fraction(vec3 world, float bias) {
    vec3 p = (u_light_view_projection * vec4(world, 1.0)).xyz * 0.5 + 0.5;  // orthographic: w = 1
    if (any(lessThan(p, vec3(0.0))) || any(greaterThan(p, vec3(1.0)))) return 1.0;
    // four bilinear comparisons half a texel apart: a 4x4-texel tent at the cost of four taps
    float sum = 0.0;
    for (int i = 0; i < 4; ++i) {
        vec2 offset = (vec2(i & 1, i >> 1) - 0.5) * SHADOW_TEXEL;
        sum += textureLod(u_shadow, vec3(p.xy + offset, p.z - bias), 0.0);
    }
    return 0.25 * sum;
}

// one bilinear comparison (a 2x2-texel filter): the robot's vertices, whose colours are interpolated anyway
float lit_fraction_vertex(vec3 world, float bias) {
    vec3 p = (u_light_view_projection * vec4(world, 1.0)).xyz * 0.5 + 0.5;
    if (any(lessThan(p, vec3(0.0))) || any(greaterThan(p, vec3(1.0)))) return 1.0;
    return textureLod(u_shadow, vec3(p.xy, p.z - bias), 0.0);
}

// display gamma 2 rather than 2.2: a square root is much cheaper than pow in llvmpipe
vec3 display(vec3 linear) {
    return sqrt(linear);
}
