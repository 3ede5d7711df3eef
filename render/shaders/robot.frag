// The lighting was done per vertex (robot.vert).
in vec3 v_colour;
out vec4 frag;
void main() {
    frag = vec4(v_colour, 1.0);
}
