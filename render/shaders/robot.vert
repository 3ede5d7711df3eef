// The robot, lit per vertex. Its meshes have more vertices than the robot covers pixels on screen
// (about 36 000 triangles for a robot 200 px long), so per-vertex lighting looks the same as
// per-pixel lighting, and llvmpipe, which shades at least a 4x4 block for every tiny triangle,
// runs a trivial fragment shader instead of the lighting. Back faces are culled: every triangle
// faces out (render/visibility.py), and a thin sheet has one triangle for each side.
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_colour;
layout(location = 3) in vec2 a_shine;
layout(location = 4) in float a_link;
out vec3 v_colour;

void main() {
    mat4 model = u_links[int(a_link + 0.5)];
    vec3 world = (model * vec4(a_position, 1.0)).xyz;
    vec3 n = normalize(mat3(model) * a_normal);  // rigid link motion: no inverse transpose needed
    float diffuse = max(dot(n, u_sun), 0.0);
    float light = lit_fraction_vertex(world, 0.0015 + 0.003 * (1.0 - diffuse));
    vec3 view = normalize(u_eye - world);
    float specular = a_shine.x * pow(max(dot(n, normalize(u_sun + view)), 0.0), a_shine.y);
    vec3 ambient = mix(GROUND_AMBIENT, SKY_AMBIENT, 0.5 + 0.5 * n.z);
    v_colour = display(a_colour * (ambient + SUN * diffuse * light) + specular * light);
    gl_Position = u_view_projection * vec4(world, 1.0);
}
