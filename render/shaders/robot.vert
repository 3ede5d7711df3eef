// The robot, lit per vertex. Its meshes have more vertices than the robot covers pixels on screen
// (37 000 triangles for a robot 200 px long), so per-vertex lighting looks the same as per-pixel
// lighting, and llvmpipe, which shades at least a 4x4 block for every tiny triangle, runs a
// trivial fragment shader instead of the lighting. Both sides are lit, because some of the CAD
// meshes' triangles are wound inwards: the fragment shader picks the side that faces the eye.
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_colour;
layout(location = 3) in vec2 a_shine;
layout(location = 4) in float a_link;
uniform mat4 u_links[MAX_LINKS];
uniform mat4 u_view_projection;
out vec3 v_front;
out vec3 v_back;

vec3 lit(vec3 n, vec3 world) {
    float diffuse = max(dot(n, u_sun), 0.0);
    float light = lit_fraction(world, 0.0015 + 0.003 * (1.0 - diffuse));
    vec3 view = normalize(u_eye - world);
    float specular = a_shine.x * pow(max(dot(n, normalize(u_sun + view)), 0.0), a_shine.y);
    vec3 ambient = mix(GROUND_AMBIENT, SKY_AMBIENT, 0.5 + 0.5 * n.z);
    return display(a_colour * (ambient + SUN * diffuse * light) + specular * light);
}

void main() {
    mat4 model = u_links[int(a_link + 0.5)];
    vec4 world = model * vec4(a_position, 1.0);
    vec3 n = normalize(mat3(model) * a_normal);  // rigid link motion: no inverse transpose needed
    v_front = lit(n, world.xyz);
    v_back = lit(-n, world.xyz);
    gl_Position = u_view_projection * world;
}
