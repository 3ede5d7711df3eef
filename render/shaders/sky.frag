// A vertical gradient from the horizon colour to a blue zenith.
in vec3 v_ray;
out vec4 frag;
uniform vec3 u_horizon;
void main() {
    vec3 direction = normalize(v_ray);
    vec3 zenith = vec3(0.20, 0.38, 0.68);
    vec3 colour = mix(u_horizon, zenith, smoothstep(0.0, 0.5, direction.z));
    frag = vec4(sqrt(colour), 1.0);
}
