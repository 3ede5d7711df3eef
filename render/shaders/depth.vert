// The robot's depth seen from the sun, for the shadow map.
layout(location = 0) in vec3 a_position;
layout(location = 4) in float a_link;
void main() {
    gl_Position = u_light_view_projection * u_links[int(a_link + 0.5)] * vec4(a_position, 1.0);
}
