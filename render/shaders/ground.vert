// A square on the ground placed by its matrix (the whole ground, or the patch the shadow map covers).
layout(location = 0) in vec3 a_position;
uniform mat4 u_model;
out vec3 v_world;
void main() {
    vec4 world = u_model * vec4(a_position, 1.0);
    v_world = world.xyz;
    gl_Position = u_view_projection * world;
}
